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

/// One --light value: "[point:]x,y,z,r,g,b", "spot:x,y,z,dx,dy,dz,r,g,b,inner,outer" (cone angles in degrees) or
/// "directional:dx,dy,dz,r,g,b"; point and spot lights may end in ",range=R". Refuses, naming the whole value,
/// what a glTF file may not hold either: negative colours, a zero direction, cones outside 0 <= inner < outer <= 90.
Light parse_light(const std::string& text, std::size_t index) {
  auto refuse = [&text](const std::string& why) { throw UsageError("--light '" + text + "': " + why); };
  std::string body = text;
  std::string kind = "point";
  if (const std::size_t colon = body.find(':'); colon != std::string::npos) {
    kind = body.substr(0, colon);
    body = body.substr(colon + 1);
    if (kind != "point" && kind != "spot" && kind != "directional") {
      refuse("unknown light type '" + kind + "'; expected point:, spot: or directional: (or x,y,z,r,g,b alone)");
    }
  }
  float range = 0.0f;
  if (const std::size_t at = body.rfind(",range="); at != std::string::npos) {
    if (kind == "directional") refuse("a directional light has no range");
    const std::string value = body.substr(at + 7);
    const double r = parse_numbers(value, 1, "--light '" + text + "': range", "a positive number")[0];
    if (!(r > 0.0) || r > 3.0e38) refuse("range=" + value + " must be positive and within float range");
    range = static_cast<float>(r);
    body = body.substr(0, at);
  }
  const std::string expected =
      kind == "spot"          ? "spot:x,y,z,dx,dy,dz,r,g,b,inner,outer (world position, direction, colour times "
                                "intensity, cone angles in degrees)"
      : kind == "directional" ? "directional:dx,dy,dz,r,g,b (direction the light travels, colour times illuminance)"
                              : "x,y,z,r,g,b (world position, colour times intensity)";
  const std::size_t count = kind == "spot" ? 11 : 6;
  std::vector<double> v;
  try {
    v = parse_numbers(body, count, "--light", expected);
  } catch (const UsageError& e) {
    // parse_numbers names only the numbers; name the whole value as given.
    const std::string message = e.what();
    const std::string quoted = "--light '" + body + "'";
    throw UsageError(message.compare(0, quoted.size(), quoted) == 0
                         ? "--light '" + text + "'" + message.substr(quoted.size())
                         : message);
  }
  for (double value : v) {
    if (std::fabs(value) > 3.0e38) refuse("value out of float range");
  }
  Light light;
  light.name = "light " + std::to_string(index);
  light.range = range;
  std::size_t next = 0;
  auto take3 = [&v, &next]() {
    const glm::dvec3 x(v[next], v[next + 1], v[next + 2]);
    next += 3;
    return x;
  };
  if (kind != "directional") light.position = glm::vec3(take3());
  if (kind != "point") {
    const glm::dvec3 direction = take3();
    const double length = std::sqrt(direction.x * direction.x + direction.y * direction.y + direction.z * direction.z);
    if (!(length > 0.0) || !std::isfinite(length)) refuse("the direction must not be zero");
    light.direction = glm::vec3(direction / length);
  }
  const glm::dvec3 color = take3();
  if (color.x < 0 || color.y < 0 || color.z < 0) refuse("colour must not be negative");
  light.color = glm::vec3(color);
  if (kind == "spot") {
    const double inner = v[next];
    const double outer = v[next + 1];
    if (!(inner >= 0.0 && inner < outer && outer <= 90.0)) {
      refuse("cone angles must satisfy 0 <= inner < outer <= 90 (degrees)");
    }
    light.type = LightType::Spot;
    constexpr double kRadiansPerDegree = 3.14159265358979323846 / 180.0;
    light.inner_cone = static_cast<float>(inner * kRadiansPerDegree);
    light.outer_cone = static_cast<float>(outer * kRadiansPerDegree);
  } else if (kind == "directional") {
    light.type = LightType::Directional;
  }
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

std::string to_string(VolumeKernel kernel) {
  switch (kernel) {
    case VolumeKernel::Blur:
      return "blur";
    case VolumeKernel::Contribution:
      return "contribution";
    case VolumeKernel::Final:
      return "final";
    case VolumeKernel::Directional:
      return "directional";
  }
  return "final";
}

void add_light_option(CLI::App& app, std::vector<Light>& lights) {
  add_converted_list<Light>(app, "--light", lights,
                            "a light, replacing the scene's (repeatable): [point:]x,y,z,r,g,b, "
                            "spot:x,y,z,dx,dy,dz,r,g,b,inner,outer (cone angles in degrees) or "
                            "directional:dx,dy,dz,r,g,b; point and spot lights may end in ,range=R",
                            parse_light, "[TYPE:]VALUES");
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
  add_enum(app, "--kernel", kernel,
           "blur, contribution or final (the diffusion, docs/method.md section 3) or directional (light gathered "
           "along rays, section 12)",
           names_of({VolumeKernel::Blur, VolumeKernel::Contribution, VolumeKernel::Final, VolumeKernel::Directional}),
           "kernel");
  add_int(app, "--rays", directional_options.surface_rays,
          "with --kernel directional: cosine-distributed rays per surface cell", 1, 4096, "1 to 4096")
      ->capture_default_str();
  add_int(app, "--probe-rays", directional_options.probe_rays,
          "with --kernel directional: rays over the sphere per probe cell", 1, 4096, "1 to 4096")
      ->capture_default_str();
  add_int(app, "--lattice-stride", directional_options.lattice_stride,
          "with --kernel directional: stride of the probe lattice away from surfaces", 2, 64, "2 to 64")
      ->capture_default_str();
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
  CLI::Option* preservation = add_float(
      app, "--preservation", params.preservation,
      "light preservation factor f in (0, 1]; 1 means none (default: 1 with --sources surfaces, 0.999 with lights)",
      [](float f) { return f > 0.0f && f <= 1.0f; }, "a value in (0, 1]");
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
  add_enum(app, "--sources", sources,
           "what the volume holds: lights (the lights in their cells, the thesis's model) or surfaces (the light "
           "the surfaces reflect: indirect light only)",
           names_of({SourceModel::Lights, SourceModel::Surfaces}), "source model");
  add_int(app, "--bounces", bounce.bounces,
          "with --sources surfaces: reflections carried, each on a settled volume (--updates and --converge per "
          "bounce); 0: all, by feedback every 16 updates (--updates in all)",
          0, 1000, "0 to 1000")
      ->capture_default_str();
  add_float(
      app, "--reach", bounce.reach_cells,
      "with --sources surfaces: how far in front of a surface its indirect light is read, in cells, at most half "
      "way to the next solid cell (0: a fifth of the grid's longest axis)",
      [](float f) { return f >= 0.0f && f <= 4096.0f; }, "0 to 4096 cells")
      ->capture_default_str();
  device.add_to(app);
  // Each source model's own f unless one is given (the --sources value is known once parsing is complete).
  app.parse_complete_callback([this, preservation] {
    params.kernel = kernel == VolumeKernel::Blur           ? KernelKind::Blur
                    : kernel == VolumeKernel::Contribution ? KernelKind::Contribution
                                                           : KernelKind::Final;
    directional_options.storage = params.storage;
    preservation_given = preservation->count() > 0;
    if (!preservation_given) params.preservation = default_preservation(sources);
  });
}

void SimulationOptions::note_ignored() const {
  if (params.kernel == KernelKind::Blur && params.preservation != 1.0f) {
    std::cerr << "irvol: note: the blur kernel has no preservation factor (docs/method.md section 3, step 1); "
                 "--preservation is "
                 "ignored\n";
  }
}

Scene load_scene_with_lights(const std::string& spec, const std::vector<Light>& lights) {
  Scene scene = load_scene(spec);
  // The scene's own facing warning is about its own lights: with --light it is made again for those.
  const std::string facing = lights_facing_report(scene);
  for (const std::string& w : scene.warnings) {
    if (!lights.empty() && w == facing) continue;
    std::cerr << "irvol: warning: " << scene.name << ": " << w << "\n";
  }
  if (!lights.empty()) {
    scene.lights = lights;
    if (has_emissive_surfaces(scene)) {
      std::cerr << "irvol: note: --light replaces the scene's lights: its emissive surfaces emit nothing\n";
      for (Material& m : scene.materials) m.emission = glm::vec3(0.0f);
    }
    const std::string given_facing = lights_facing_report(scene);
    if (!given_facing.empty()) std::cerr << "irvol: warning: " << scene.name << ": " << given_facing << "\n";
  }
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
  prepared.device = device;
  Simulation::check_fits(device, prepared.grid, params);

  const auto voxelize_started = std::chrono::steady_clock::now();
  prepared.solid = o.voxelizer == Voxelizer::Device ? voxelize_on_device(device, scene, prepared.grid)
                                                    : voxelize_reference(scene, prepared.grid);
  if (o.fill_interior) fill_interior(prepared.solid, prepared.grid.dims);
  prepared.voxelize_seconds = seconds_since(voxelize_started);

  prepared.simulation = std::make_unique<Simulation>(device, prepared.grid, prepared.solid, params);
  prepared.lights = direct_lights(scene, prepared.grid);
  if (prepared.lights.empty()) {
    throw SceneError(scene.name +
                     ": the scene has no light: no punctual light and no emissive surface (--light "
                     "adds one)");
  }
  if (o.directional() && params.visibility) {
    throw UsageError("--visibility is an extension of the diffusion's kernels: --kernel directional has its own "
                     "visibility (rays through the grid)");
  }
  if (o.sources == SourceModel::Surfaces || o.directional()) {
    if (params.visibility) {
      throw UsageError("--visibility tracks the nearest light of held light cells: it needs --sources lights");
    }
    prepared.surfaces = std::make_unique<SurfaceSources>(device, scene, prepared.grid, prepared.solid);
    prepared.surfaces->set_lights(prepared.lights);
    if (prepared.surfaces->cells().size() == 0) {
      throw SceneError(scene.name + ": no surface cell: no solid cell of the grid faces open space");
    }
    if (o.sources == SourceModel::Surfaces && prepared.surfaces->first_bounce_power() <= 0.0) {
      std::cerr << "irvol: warning: " << scene.name << ": no surface cell receives direct light from the "
                << prepared.lights.size() << " lights: the volume stays dark\n";
    }
    if (o.directional()) {
      prepared.directional = std::make_unique<DirectionalVolume>(device, prepared.grid, prepared.solid,
                                                                 prepared.surfaces->cells(), o.directional_options);
    }
    if (o.sources == SourceModel::Surfaces && !o.directional()) prepared.surfaces->hold_in(*prepared.simulation);
  }
  if (o.sources == SourceModel::Lights) prepared.simulation->set_lights(prepared.lights);
  prepared.simulation->reset();
  std::size_t notes = 0;
  for (const LightPlacement& p : prepared.simulation->light_placements()) {
    if (p.note.empty()) continue;
    // Emitter pieces sit on their surface, in solid cells: their notes would be one per piece.
    if (prepared.lights[static_cast<std::size_t>(p.light)].type == LightType::Emitter) {
      ++notes;
      continue;
    }
    std::cerr << "irvol: light " << p.light << ": " << p.note << "\n";
  }
  if (notes > 0) {
    std::cerr << "irvol: note: " << notes << " of the emissive surfaces' "
              << prepared.lights.size() - scene.lights.size()
              << " pieces lie in solid cells and are held in a neighbouring open cell (or nowhere)\n";
  }
  if (params.storage == Storage::Half) note_half_clamping(prepared);
  return prepared;
}

float directional_tolerance(const SimulationOptions& o) { return o.converge > 0.0f ? o.converge : 1e-4f; }

RunReport run_directional(DirectionalVolume& volume, const SurfaceSources& sources, const std::vector<Light>& lights,
                          bool surfaces_model, const SimulationOptions& o) {
  RunReport report;
  const auto started = std::chrono::steady_clock::now();
  if (surfaces_model) {
    volume.set_direct(sources.direct());
    report.convergence = volume.settle(directional_tolerance(o), o.updates);
  } else {
    volume.set_lights(lights);
    report.convergence.converged = true;
  }
  report.seconds = seconds_since(started);
  return report;
}

RunReport run_updates(PreparedSimulation& prepared, const SimulationOptions& o) {
  if (o.directional() && prepared.directional && prepared.surfaces) {
    return run_directional(*prepared.directional, *prepared.surfaces, prepared.lights,
                           o.sources == SourceModel::Surfaces, o);
  }
  Simulation& sim = *prepared.simulation;
  RunReport report;
  const auto started = std::chrono::steady_clock::now();
  if (o.sources == SourceModel::Surfaces && prepared.surfaces) {
    report.bounces = run_bounces(sim, *prepared.surfaces, o.bounce, o.converge > 0.0f ? o.converge : 0.0f, o.updates);
    report.convergence = report.bounces.last;
    report.convergence.updates = report.bounces.updates;
  } else if (o.converge > 0.0f) {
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
  if (o.directional() && prepared.directional) {
    const DirectionalVolume& d = *prepared.directional;
    summary << "irvol: " << prepared.scene.name << " on " << prepared.simulation->device_info().name << ": grid "
            << grid.dims.x << "x" << grid.dims.y << "x" << grid.dims.z << ", " << d.description() << " ("
            << d.surface_count() << " surface cells, ray tables in " << std::fixed << std::setprecision(3)
            << d.trace_seconds() << " s), sources " << to_string(o.sources) << ": ";
    if (o.sources == SourceModel::Surfaces) {
      summary << report.convergence.updates << " bounces, "
              << (report.convergence.converged ? "settled" : "not settled") << " at change " << std::defaultfloat
              << report.convergence.last_change << " (relative, tolerance " << directional_tolerance(o) << ")";
    } else {
      summary << "direct light of " << prepared.lights.size() << " lights";
    }
    summary << " in " << std::fixed << std::setprecision(3) << report.seconds << " s";
    return summary.str();
  }
  summary << "irvol: " << prepared.scene.name << " on " << prepared.simulation->device_info().name << ": grid "
          << grid.dims.x << "x" << grid.dims.y << "x" << grid.dims.z << ", " << report.convergence.updates
          << " updates (" << to_string(params.kernel) << ", " << params.neighbours
          << " neighbours, f=" << params.preservation << ", " << to_string(params.storage);
  if (params.visibility) summary << ", visibility T=" << params.visibility_threshold;
  if (o.sources == SourceModel::Surfaces && prepared.surfaces) {
    summary << ", sources surfaces: " << prepared.surfaces->cells().size() << " surface cells, direct light of "
            << prepared.surfaces->light_count() << " lights in " << std::fixed << std::setprecision(3)
            << prepared.surfaces->direct_seconds() << std::defaultfloat << " s, ";
    if (o.bounce.bounces > 0) {
      summary << report.bounces.bounces << (report.bounces.bounces == 1 ? " bounce" : " bounces");
    } else {
      summary << "all bounces (" << report.bounces.gathers << " gathers"
              << (report.bounces.converged ? ", settled)" : ", not settled)");
    }
    if (report.bounces.rebalances > 0) {
      const glm::vec3 k = report.bounces.balance;
      summary << ", balance " << std::setprecision(3) << k.x << "/" << k.y << "/" << k.z
              << (report.bounces.balanced ? "" : " (not settled)");
    } else if (o.bounce.balance) {
      // The balance needs a settled volume (docs/method.md section 11).
      summary << (o.converge > 0.0f ? ", not balanced: not settled within --updates"
                                    : ", not balanced: needs --converge");
    }
  }
  if (o.converge > 0.0f) {
    summary << (report.convergence.converged ? ", converged" : ", not converged") << " at change "
            << report.convergence.last_change;
  }
  summary << ") in " << std::fixed << std::setprecision(3) << report.seconds << " s: " << std::scientific
          << std::setprecision(3) << report.cell_updates_per_second << " cell updates/s";
  return summary.str();
}

}  // namespace irvol::cli
