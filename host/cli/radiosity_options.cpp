#include "radiosity_options.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "irvol/error.hpp"
#include "irvol/io.hpp"

namespace irvol::cli {

namespace {

nlohmann::json vec_json(const glm::vec3& v) { return {v.x, v.y, v.z}; }

/// One carriage-returned line on a terminal: progress is log(unshot) against log(tolerance), since the
/// unshot power falls roughly geometrically.
void draw_progress(const RadiosityProgress& p, double tolerance, bool done) {
  const double fraction =
      p.unshot_fraction <= 0.0 ? 1.0 : std::clamp(std::log(p.unshot_fraction) / std::log(tolerance), 0.0, 1.0);
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(fraction * kWidth);
  std::ostringstream line;
  line << "\rradiosity [" << std::string(static_cast<std::size_t>(filled), '#')
       << std::string(static_cast<std::size_t>(kWidth - filled), ' ') << "] unshot " << std::fixed
       << std::setprecision(2) << p.unshot_fraction * 100.0 << " %, " << p.shots << " shots, " << std::setprecision(0)
       << (p.seconds > 0.0 ? p.shots / p.seconds : 0.0) << " shots/s   ";
  std::cerr << line.str() << (done ? "\n" : "") << std::flush;
}

}  // namespace

void RadiosityCliOptions::add_to(CLI::App& app) {
  app.add_option("--patch-size", patch_size,
                 "longest patch edge in world units (default: 1/12 of the scene's largest extent)");
  app.add_option("--tolerance", tolerance, "stop when the unshot power is below this fraction of the emitted power")
      ->capture_default_str();
  app.add_option("--max-shots", max_shots, "stop after this many shots")->capture_default_str();
  app.add_option("--samples", samples, "k: k x k sample points per patch for visibility and form factors")
      ->capture_default_str();
}

void RadiosityCliOptions::validate() const {
  if (!(patch_size >= 0.0f) || !std::isfinite(patch_size)) {
    throw UsageError("--patch-size " + std::to_string(patch_size) + ": expected a positive length in world units");
  }
  if (!(tolerance > 0.0 && tolerance < 1.0)) {
    throw UsageError("--tolerance " + std::to_string(tolerance) + ": expected a fraction in (0, 1)");
  }
  if (max_shots < 0) throw UsageError("--max-shots " + std::to_string(max_shots) + ": expected 0 or more");
  if (samples < 1 || samples > 16) throw UsageError("--samples " + std::to_string(samples) + ": expected 1 to 16");
}

RadiosityOptions RadiosityCliOptions::options() const {
  RadiosityOptions o;
  o.patch_size = patch_size;
  o.tolerance = tolerance;
  o.max_shots = max_shots;
  o.samples_per_side = samples;
  if (isatty(STDERR_FILENO)) {
    const double t = tolerance;
    o.progress = [t](const RadiosityProgress& p) { draw_progress(p, t, p.finished); };
  }
  return o;
}

nlohmann::json write_patches_csv(const std::filesystem::path& dir, const RadiositySolution& s) {
  std::ostringstream csv;
  csv << "id,cx,cy,cz,nx,ny,nz,area,albedo_r,albedo_g,albedo_b,irradiance_r,irradiance_g,irradiance_b,direct_r,"
         "direct_g,direct_b\n";
  csv << std::setprecision(9);
  std::size_t rows = 0;
  for (std::size_t p = 0; p < s.patches.size(); ++p) {
    const Patch& patch = s.patches[p];
    if (patch.exposed_area <= 0.0f) continue;  // wholly inside closed geometry: not a surface
    ++rows;
    csv << p;
    for (const glm::vec3& v : {patch.exposed_centre, patch.normal}) csv << ',' << v.x << ',' << v.y << ',' << v.z;
    csv << ',' << patch.exposed_area;
    for (const glm::vec3& v : {patch.albedo, s.irradiance[p], s.direct[p]}) csv << ',' << v.x << ',' << v.y << ',' << v.z;
    csv << '\n';
  }
  write_file_atomic(dir / "patches.csv", csv.str());
  return {{"file", "patches.csv"}, {"rows", rows}};
}

nlohmann::json radiosity_json(const Scene& scene, const RadiositySolution& s, const RadiosityCliOptions& o) {
  nlohmann::json lights = nlohmann::json::array();
  for (const PointLight& l : scene.lights) {
    lights.push_back({{"name", l.name}, {"position", vec_json(l.position)}, {"intensity", vec_json(l.color)}});
  }
  return {
      {"format", "irvol-radiosity-1"},
      {"scene", scene.name},
      {"triangles", scene.triangle_count()},
      {"patches", std::count_if(s.patches.begin(), s.patches.end(),
                                [](const Patch& p) { return p.exposed_area > 0.0f; })},
      {"buriedPatches", std::count_if(s.patches.begin(), s.patches.end(),
                                      [](const Patch& p) { return p.exposed_area <= 0.0f; })},
      {"patchSize", s.patch_size},
      {"samplesPerPatch", o.samples * o.samples},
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
}

std::string radiosity_summary(const RadiositySolution& s) {
  std::ostringstream line;
  const auto exposed =
      std::count_if(s.patches.begin(), s.patches.end(), [](const Patch& p) { return p.exposed_area > 0.0f; });
  line << "radiosity: " << exposed << " patches (size " << s.patch_size << "), " << s.shots << " shots, unshot "
       << std::fixed << std::setprecision(2) << s.unshot_fraction * 100.0 << " % of emitted ("
       << (s.converged ? "converged" : "not converged") << "), " << s.rays << " rays in " << std::setprecision(2)
       << s.seconds << " s";
  return line.str();
}

}  // namespace irvol::cli
