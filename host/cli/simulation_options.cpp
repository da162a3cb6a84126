#include "simulation_options.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>

#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "irvol/voxelize.hpp"
#include "typed_options.hpp"

namespace irvol::cli {

namespace {

constexpr int kMaxCellsPerAxis = 16384;

glm::ivec3 parse_grid(const std::string& text) {
  const auto v = parse_numbers(text, 3, "--grid", "NX,NY,NZ (whole numbers from 3 to 16384)");
  glm::ivec3 dims;
  for (int a = 0; a < 3; ++a) {
    if (v[static_cast<std::size_t>(a)] != std::floor(v[static_cast<std::size_t>(a)]) ||
        v[static_cast<std::size_t>(a)] < 3 || v[static_cast<std::size_t>(a)] > kMaxCellsPerAxis) {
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

/// Half storage clamps every value to its largest value, 65504; says so once when a light cell starts above it.
void note_half_clamping(const PreparedSimulation& prepared) {
  const float largest = StorageFormat::of(Storage::Half).largest_value;
  const Injection injection = injection_from(prepared.grid, prepared.simulation->light_placements());
  float brightest = 0.0f;
  std::size_t over = 0;
  for (const glm::vec3& c : injection.colors) {
    const float m = std::max({c.x, c.y, c.z});
    if (m > largest) ++over;
    brightest = std::max(brightest, m);
  }
  if (over == 0) return;
  std::cerr << "irvol: note: " << over << (over == 1 ? " light cell has" : " light cells have")
            << " a colour channel above " << largest << " (the brightest " << brightest
            << "), the largest half-precision value; --storage half clamps it to " << largest
            << " (--storage float keeps it)\n";
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

std::string to_string(Voxelizer voxelizer) { return voxelizer == Voxelizer::Cpu ? "cpu" : "device"; }

void add_light_option(CLI::App& app, std::vector<PointLight>& lights) {
  add_converted_list<PointLight>(app, "--light", lights,
                                 "x,y,z,r,g,b: a point light (replaces the scene's; repeatable)", parse_light,
                                 "X,Y,Z,R,G,B");
}

void SimulationOptions::add_to(CLI::App& app) {
  app.add_option("scene", scene, "glTF file (.gltf/.glb) or builtin:cornell / builtin:corridor")->capture_default_str();
  add_int(app, "--resolution", resolution, "cells along the longest axis, padding included", 3, kMaxCellsPerAxis,
          "3 to 16384 cells")
      ->capture_default_str();
  add_converted<std::optional<glm::ivec3>>(
      app, "--grid", grid, "exact grid size NX,NY,NZ (instead of --resolution)",
      [](const std::string& text) { return std::optional<glm::ivec3>(parse_grid(text)); }, "NX,NY,NZ");
  app.add_flag("--fill-interior", fill_interior, "mark the inside of closed models solid");
  add_enum(app, "--voxelizer", voxelizer, "device (OpenCL) or cpu", names_of({Voxelizer::Device, Voxelizer::Cpu}),
           "voxelizer");
  add_enum(app, "--kernel", params.kernel, "blur, contribution or final (docs/method.md section 3)",
           names_of({KernelKind::Blur, KernelKind::Contribution, KernelKind::Final}), "kernel");
  add_converted<int>(
      app, "--neighbours", params.neighbours, "6, 18 or 26 (18 and 26: diagonal sampling)",
      [](const std::string& text) {
        int n = 0;
        if (!CLI::detail::lexical_cast(text, n) || (n != 6 && n != 18 && n != 26)) {
          throw UsageError("--neighbours " + text + ": expected 6, 18 or 26");
        }
        return n;
      },
      "INT")
      ->capture_default_str();
  add_float(
      app, "--preservation", params.preservation, "light preservation factor f in (0, 1]; 1 means none",
      [](float f) { return f > 0.0f && f <= 1.0f; }, "a value in (0, 1]")
      ->capture_default_str();
  add_enum(app, "--storage", params.storage, "float or half", names_of({Storage::Float, Storage::Half}), "storage");
  add_int(app, "--updates", updates, "updates to run (the maximum, with --converge)", 0,
          std::numeric_limits<int>::max(), "0 or more (at most 2147483647)")
      ->capture_default_str();
  add_float(
      app, "--converge", converge, "stop once max |B - A| of an update falls below this tolerance",
      [](float t) { return t == -1.0f || (t > 0.0f && std::isfinite(t)); }, "a positive tolerance");
  app.add_flag("--visibility", params.visibility,
               "the cell visibility extension: less light behind occluders (docs/method.md section 5)");
  add_float(
      app, "--visibility-threshold", params.visibility_threshold,
      "scale the light of cells whose visibility is below this, in [0, 1]",
      [](float t) { return t >= 0.0f && t <= 1.0f; }, "a value in [0, 1]")
      ->capture_default_str();
  add_light_option(app, lights);
  device.add_to(app);
}

void SimulationOptions::note_ignored() const {
  if (params.kernel == KernelKind::Blur && params.preservation != 1.0f) {
    std::cerr << "irvol: note: the blur kernel has no preservation factor (docs/method.md section 3, step 1); "
                 "--preservation is "
                 "ignored\n";
  }
}

Scene load_scene_with_lights(const std::string& spec, const std::vector<PointLight>& lights) {
  Scene scene = load_scene(spec);
  for (const std::string& w : scene.warnings) std::cerr << "irvol: warning: " << scene.name << ": " << w << "\n";
  if (!lights.empty()) scene.lights = lights;
  return scene;
}

void ensure_parent_writable(const std::string& file) {
  const std::filesystem::path parent = std::filesystem::path(file).parent_path();
  if (!parent.empty()) ensure_writable_directory(parent);
}

PreparedSimulation prepare_simulation(const SimulationOptions& o) {
  const SimulationParams& params = o.params;
  PreparedSimulation prepared;
  prepared.scene = load_scene_with_lights(o.scene, o.lights);
  Scene& scene = prepared.scene;
  check_has_surface(scene);

  try {
    prepared.grid = o.grid ? fit_grid_dims(scene.bounds(), *o.grid) : fit_grid(scene.bounds(), o.resolution);
  } catch (const UsageError& e) {
    throw SceneError(scene.name + ": cannot fit a grid to the scene: " + e.what());
  }
  Device device = o.device.open();
  Simulation::check_fits(device, prepared.grid, params);

  const auto voxelize_started = std::chrono::steady_clock::now();
  prepared.solid = o.voxelizer == Voxelizer::Device ? voxelize_on_device(device, scene, prepared.grid)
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
          << " updates (" << to_string(params.kernel) << ", " << params.neighbours
          << " neighbours, f=" << params.preservation << ", " << to_string(params.storage);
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
