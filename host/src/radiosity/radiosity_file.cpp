#include "irvol/radiosity_file.hpp"

#include <algorithm>
#include <iomanip>
#include <sstream>

#include <nlohmann/json.hpp>

namespace irvol {

namespace {

nlohmann::json vec_json(const glm::vec3& v) { return {v.x, v.y, v.z}; }

bool exposed(const Patch& p) { return p.exposed_area > 0.0f; }
bool buried(const Patch& p) { return p.exposed_area <= 0.0f; }
bool emits(const Patch& p) { return exposed(p) && (p.emitted.x > 0.0f || p.emitted.y > 0.0f || p.emitted.z > 0.0f); }

}  // namespace

std::string patches_csv(const RadiositySolution& s) {
  std::ostringstream csv;
  csv << "id,cx,cy,cz,nx,ny,nz,area,albedo_r,albedo_g,albedo_b,irradiance_r,irradiance_g,irradiance_b,direct_r,"
         "direct_g,direct_b,emitted_r,emitted_g,emitted_b\n";
  csv << std::setprecision(9);
  for (std::size_t p = 0; p < s.patches.size(); ++p) {
    const Patch& patch = s.patches[p];
    if (buried(patch)) continue;
    csv << p;
    for (const glm::vec3& v : {patch.exposed_centre, patch.normal}) csv << ',' << v.x << ',' << v.y << ',' << v.z;
    csv << ',' << patch.exposed_area;
    for (const glm::vec3& v : {patch.albedo, s.irradiance[p], s.direct[p], patch.emitted})
      csv << ',' << v.x << ',' << v.y << ',' << v.z;
    csv << '\n';
  }
  return csv.str();
}

std::string radiosity_json(const Scene& scene, const RadiositySolution& s, const RadiosityOptions& o) {
  nlohmann::json lights = nlohmann::json::array();
  for (const Light& l : scene.lights) {
    nlohmann::json light = {{"name", l.name},
                            {"type", to_string(l.type)},
                            {"position", vec_json(l.position)},
                            {"intensity", vec_json(l.color)},
                            {"power", light_power(l, scene.bounds())}};
    // What the type needs beyond position and colour, as in grid.json.
    if (l.type != LightType::Point) light["direction"] = vec_json(l.direction);
    if (l.type == LightType::Spot) {
      light["innerConeAngle"] = l.inner_cone;
      light["outerConeAngle"] = l.outer_cone;
    }
    if (l.range > 0.0f && l.type != LightType::Directional) light["range"] = l.range;
    lights.push_back(light);
  }
  const nlohmann::json j = {
      {"format", "irvol-radiosity-1"},
      {"scene", scene.name},
      {"triangles", scene.triangle_count()},
      {"patches", std::count_if(s.patches.begin(), s.patches.end(), exposed)},
      {"buriedPatches", std::count_if(s.patches.begin(), s.patches.end(), buried)},
      {"patchSize", s.patch_size},
      {"samplesPerPatch", o.samples_per_side * o.samples_per_side},
      {"tolerance", o.tolerance},
      {"maxShots", o.max_shots},
      {"shots", s.shots},
      {"emitterShots", s.emitter_shots},
      {"emissivePatches", std::count_if(s.patches.begin(), s.patches.end(), emits)},
      {"converged", s.converged},
      {"emittedPower", s.emitted_power},
      {"unshotPower", s.unshot_power},
      {"unshotFraction", s.unshot_fraction},
      {"seconds", s.seconds},
      {"rays", s.rays},
      {"lights", lights},
      {"units",
       "irradiance and emitted exitance (pi * emission) in the lights' intensity units per squared world unit (a "
       "directional light's intensity is its irradiance); power summed over RGB"},
      {"estimator",
       "point light: I * solid angle / area over the sub-triangles a ray from the light reaches; spot or range: the "
       "same per sub-triangle times the cone falloff and range window at its sample; directional: E cos times the "
       "share of samples whose ray towards the light leaves the scene; emissive patches shoot pi * emission once "
       "as direct light; form factors: mean over the shooter's samples of the exact point-to-triangle form factor "
       "(clipped to the tangent plane) times one visibility ray to a sample of the receiver; samples: centroids of "
       "k x k sub-triangles; a double-sided triangle's pieces are two patches, one per side"},
  };
  return j.dump(2) + "\n";
}

}  // namespace irvol
