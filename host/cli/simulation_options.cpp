#include "simulation_options.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>

#include <glm/geometric.hpp>

#include "irvol/error.hpp"
#include "irvol/voxelize.hpp"

namespace irvol::cli {

namespace {

/// Splits "a,b,c" into exactly `count` finite numbers; throws UsageError naming the option otherwise.
std::vector<double> parse_numbers(const std::string& text, std::size_t count, const std::string& option,
                                  const std::string& expected) {
  std::vector<double> values;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    std::size_t used = 0;
    double v = 0.0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    while (used < item.size() && std::isspace(static_cast<unsigned char>(item[used]))) ++used;
    if (item.empty() || used != item.size() || !std::isfinite(v)) {
      throw UsageError(option + " '" + text + "': '" + item + "' is not a finite number; expected " + expected);
    }
    values.push_back(v);
  }
  if (values.size() != count || (!text.empty() && text.back() == ',')) {
    throw UsageError(option + " '" + text + "': expected " + expected);
  }
  return values;
}

constexpr int kMaxCellsPerAxis = 16384;

glm::ivec3 parse_grid(const std::string& text) {
  const auto v = parse_numbers(text, 3, "--grid", "NX,NY,NZ (whole numbers from 3 to 16384)");
  glm::ivec3 dims;
  for (int a = 0; a < 3; ++a) {
    if (v[static_cast<std::size_t>(a)] != std::floor(v[static_cast<std::size_t>(a)]) || v[static_cast<std::size_t>(a)] < 3 ||
        v[static_cast<std::size_t>(a)] > kMaxCellsPerAxis) {
      throw UsageError("--grid '" + text + "': each size must be a whole number from 3 to 16384");
    }
    dims[a] = static_cast<int>(v[static_cast<std::size_t>(a)]);
  }
  return dims;
}

PointLight parse_light(const std::string& text, std::size_t index) {
  const auto v = parse_numbers(text, 6, "--light", "x,y,z,r,g,b (world position, colour times intensity)");
  for (std::size_t c = 0; c < 6; ++c) {
    if (std::fabs(v[c]) > 3.0e38) throw UsageError("--light '" + text + "': value out of float range");
  }
  if (v[3] < 0 || v[4] < 0 || v[5] < 0) throw UsageError("--light '" + text + "': colour must not be negative");
  PointLight light;
  light.name = "light " + std::to_string(index);
  light.position = glm::vec3(static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2]));
  light.color = glm::vec3(static_cast<float>(v[3]), static_cast<float>(v[4]), static_cast<float>(v[5]));
  return light;
}

/// Refuses a scene whose every triangle has zero area (points and segments): it has no surface to voxelize.
void check_has_area(const Scene& scene) {
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const glm::dvec3 a(scene.positions[scene.indices[3 * t]]);
    const glm::dvec3 b(scene.positions[scene.indices[3 * t + 1]]);
    const glm::dvec3 c(scene.positions[scene.indices[3 * t + 2]]);
    const glm::dvec3 n = glm::cross(b - a, c - a);
    if (n.x != 0.0 || n.y != 0.0 || n.z != 0.0) return;
  }
  throw SceneError(scene.name + ": all " + std::to_string(scene.triangle_count()) +
                   " triangles have zero area (degenerate mesh): there is no surface to voxelize");
}

/// Half storage clamps every value to 65504 (kernels/grid.clh); says so once when a light cell starts above it.
void note_half_clamping(const PreparedSimulation& prepared) {
  constexpr float kHalfMax = 65504.0f;
  const Injection injection = injection_from(prepared.grid, prepared.simulation->light_placements());
  float brightest = 0.0f;
  std::size_t over = 0;
  for (const glm::vec3& c : injection.colors) {
    const float m = std::max({c.x, c.y, c.z});
    if (m > kHalfMax) ++over;
    brightest = std::max(brightest, m);
  }
  if (over == 0) return;
  std::cerr << "irvol: note: " << over << (over == 1 ? " light cell has" : " light cells have")
            << " a colour channel above 65504 (the brightest " << brightest
            << "), the largest half-precision value; --storage half clamps it to 65504 (--storage float keeps it)\n";
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

void SimulationOptions::add_to(CLI::App& app) {
  app.add_option("scene", scene, "glTF file (.gltf/.glb) or builtin:cornell / builtin:corridor")->capture_default_str();
  app.add_option("--resolution", resolution, "cells along the longest axis, padding included")->capture_default_str();
  app.add_option("--grid", grid, "exact grid size NX,NY,NZ (instead of --resolution)");
  app.add_flag("--fill-interior", fill_interior, "mark the inside of closed models solid");
  app.add_option("--voxelizer", voxelizer, "device (OpenCL) or cpu")->capture_default_str();
  app.add_option("--kernel", kernel, "blur, contribution or final (METHOD.md section 3)")->capture_default_str();
  app.add_option("--neighbours", neighbours, "6, 18 or 26 (18 and 26: diagonal sampling)")->capture_default_str();
  app.add_option("--preservation", preservation, "light preservation factor f in (0, 1]; 1 means none")
      ->capture_default_str();
  app.add_option("--storage", storage, "float or half")->capture_default_str();
  app.add_option("--updates", updates, "updates to run (the maximum, with --converge)")->capture_default_str();
  app.add_option("--converge", converge, "stop once max |B - A| of an update falls below this tolerance");
  app.add_flag("--visibility", visibility, "the cell visibility extension: less light behind occluders (METHOD.md 5)");
  app.add_option("--visibility-threshold", visibility_threshold,
                 "scale the light of cells whose visibility is below this, in [0, 1]")
      ->capture_default_str();
  app.add_option("--light", lights, "x,y,z,r,g,b: a point light (replaces the scene's; repeatable)");
  device.add_to(app);
}

SimulationParams SimulationOptions::params() const {
  SimulationParams p;
  p.kernel = parse_kernel(kernel);
  p.neighbours = neighbours;
  p.preservation = preservation;
  p.storage = parse_storage(storage);
  p.visibility = visibility;
  p.visibility_threshold = visibility_threshold;
  if (!(visibility_threshold >= 0.0f && visibility_threshold <= 1.0f)) {
    throw UsageError("--visibility-threshold " + std::to_string(visibility_threshold) + ": expected a value in [0, 1]");
  }
  p.validate();
  return p;
}

void SimulationOptions::validate() const {
  const SimulationParams p = params();
  if (updates < 0) throw UsageError("--updates " + std::to_string(updates) + ": expected 0 or more");
  if (converge == 0.0f || (converge < 0.0f && converge != -1.0f) || !std::isfinite(converge)) {
    throw UsageError("--converge " + std::to_string(converge) + ": expected a positive tolerance");
  }
  if (voxelizer != "device" && voxelizer != "cpu") {
    throw UsageError("--voxelizer '" + voxelizer + "': expected device or cpu");
  }
  if (resolution < 3 || resolution > kMaxCellsPerAxis) {
    throw UsageError("--resolution " + std::to_string(resolution) + ": expected 3 to 16384 cells");
  }
  if (!grid.empty()) parse_grid(grid);
  for (std::size_t l = 0; l < lights.size(); ++l) parse_light(lights[l], l);
  if (p.kernel == KernelKind::Blur && p.preservation != 1.0f) {
    std::cerr << "irvol: note: the blur kernel has no preservation factor (METHOD.md 3.1); --preservation is ignored\n";
  }
}

Scene load_scene_with_lights(const std::string& spec, const std::vector<std::string>& lights) {
  for (std::size_t l = 0; l < lights.size(); ++l) parse_light(lights[l], l);  // refuse bad text before loading
  Scene scene = load_scene(spec);
  for (const std::string& w : scene.warnings) std::cerr << "irvol: warning: " << scene.name << ": " << w << "\n";
  if (!lights.empty()) {
    scene.lights.clear();
    for (std::size_t l = 0; l < lights.size(); ++l) scene.lights.push_back(parse_light(lights[l], l));
  }
  return scene;
}

PreparedSimulation prepare_simulation(const SimulationOptions& o) {
  const SimulationParams params = o.params();
  PreparedSimulation prepared;
  prepared.scene = load_scene_with_lights(o.scene, o.lights);
  Scene& scene = prepared.scene;
  if (scene.triangle_count() == 0) throw SceneError(scene.name + ": the scene has no triangles to voxelize");
  check_has_area(scene);

  try {
    prepared.grid =
        o.grid.empty() ? fit_grid(scene.bounds(), o.resolution) : fit_grid_dims(scene.bounds(), parse_grid(o.grid));
  } catch (const UsageError& e) {
    throw SceneError(scene.name + ": cannot fit a grid to the scene: " + e.what());
  }
  Device device = Device::open(o.device.selection());
  Simulation::check_fits(device, prepared.grid, params);

  const auto voxelize_started = std::chrono::steady_clock::now();
  prepared.solid = o.voxelizer == "device" ? voxelize_on_device(device, scene, prepared.grid)
                                           : voxelize_reference(scene, prepared.grid);
  if (o.fill_interior) fill_interior(prepared.solid, prepared.grid.dims);
  prepared.voxelize_seconds = seconds_since(voxelize_started);

  prepared.simulation = std::make_unique<Simulation>(device, prepared.grid, prepared.solid, params);
  prepared.simulation->set_lights(scene.lights);
  prepared.simulation->reset();
  for (const LightPlacement& p : prepared.simulation->light_placements()) {
    if (!p.note.empty()) std::cerr << "irvol: light " << p.light << ": " << p.note << "\n";
  }
  if (params.storage == Storage::Half) note_half_clamping(prepared);
  return prepared;
}

RunReport run_updates(PreparedSimulation& prepared, const SimulationOptions& o) {
  Simulation& sim = *prepared.simulation;
  RunReport report;
  const auto started = std::chrono::steady_clock::now();
  if (o.converge > 0.0f) {
    report.convergence = sim.run_until_converged(o.converge, o.updates);
  } else {
    sim.step(o.updates);
    report.convergence.updates = o.updates;
  }
  sim.finish();
  report.seconds = seconds_since(started);
  const double cells = static_cast<double>(prepared.grid.cell_count());
  report.cell_updates_per_second = report.seconds > 0.0 ? cells * report.convergence.updates / report.seconds : 0.0;
  return report;
}

std::string summary_line(const PreparedSimulation& prepared, const SimulationOptions& o, const RunReport& report) {
  const SimulationParams& params = prepared.simulation->params();
  const GridSpec& grid = prepared.grid;
  std::ostringstream summary;
  summary << "irvol: " << prepared.scene.name << " on " << prepared.simulation->device_info().name << ": grid "
          << grid.dims.x << "x" << grid.dims.y << "x" << grid.dims.z << ", " << report.convergence.updates
          << " updates (" << to_string(params.kernel) << ", " << params.neighbours << " neighbours, f="
          << params.preservation << ", " << to_string(params.storage);
  if (params.visibility) summary << ", visibility T=" << params.visibility_threshold;
  if (o.converge > 0.0f) {
    summary << (report.convergence.converged ? ", converged" : ", not converged") << " at change "
            << report.convergence.last_change;
  }
  summary << ") in " << std::fixed << std::setprecision(3) << report.seconds << " s: " << std::scientific
          << std::setprecision(3) << report.cell_updates_per_second << " cell updates/s";
  return summary.str();
}

}  // namespace irvol::cli
