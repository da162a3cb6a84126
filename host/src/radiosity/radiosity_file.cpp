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

}  // namespace

std::string patches_csv(const RadiositySolution& s) {
  std::ostringstream csv;
  csv << "id,cx,cy,cz,nx,ny,nz,area,albedo_r,albedo_g,albedo_b,irradiance_r,irradiance_g,irradiance_b,direct_r,"
         "direct_g,direct_b\n";
  csv << std::setprecision(9);
  for (std::size_t p = 0; p < s.patches.size(); ++p) {
    const Patch& patch = s.patches[p];
    if (buried(patch)) continue;
    csv << p;
    for (const glm::vec3& v : {patch.exposed_centre, patch.normal}) csv << ',' << v.x << ',' << v.y << ',' << v.z;
    csv << ',' << patch.exposed_area;
    for (const glm::vec3& v : {patch.albedo, s.irradiance[p], s.direct[p]})
      csv << ',' << v.x << ',' << v.y << ',' << v.z;
    csv << '\n';
  }
  return csv.str();
}

std::string radiosity_json(const Scene& scene, const RadiositySolution& s, const RadiosityOptions& o) {
  nlohmann::json lights = nlohmann::json::array();
  for (const PointLight& l : scene.lights) {
    lights.push_back({{"name", l.name}, {"position", vec_json(l.position)}, {"intensity", vec_json(l.color)}});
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
      {"converged", s.converged},
      {"emittedPower", s.emitted_power},
      {"unshotPower", s.unshot_power},
      {"unshotFraction", s.unshot_fraction},
      {"seconds", s.seconds},
      {"rays", s.rays},
      {"lights", lights},
      {"units", "irradiance in the lights' intensity units per squared world unit; power summed over RGB"},
      {"estimator",
       "direct: I * solid angle / area times the visible fraction of the patch's samples; form factors: mean over "
       "the shooter's samples of the exact point-to-triangle form factor (clipped to the tangent plane) times one "
       "visibility ray to a sample of the receiver; samples: centroids of k x k sub-triangles"},
  };
  return j.dump(2) + "\n";
}

}  // namespace irvol
