#include "simulation_options.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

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

}  // namespace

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
  add_converted<std::optional<double>>(
      app, "--time", time,
      "pose the scene's animations at this time in seconds before voxelizing (each clamped to its own range; "
      "default: the rest pose)",
      [](const std::string& text) {
        return std::optional<double>(parse_numbers(text, 1, "--time", "a time in seconds")[0]);
      },
      "SECONDS");
  add_int(app, "--resolution", setup.resolution, "cells along the longest axis, padding included", 3,
          kMaxCellsPerAxis, "3 to 16384 cells")
      ->capture_default_str();
  add_converted<std::optional<glm::ivec3>>(
      app, "--grid", setup.grid, "exact grid size NX,NY,NZ (instead of --resolution)",
      [](const std::string& text) { return std::optional<glm::ivec3>(parse_grid(text)); }, "NX,NY,NZ");
  app.add_flag("--fill-interior", setup.fill_interior, "mark the inside of closed models solid");
  add_enum(app, "--voxelizer", setup.voxelizer, "device (OpenCL) or cpu",
           names_of({Voxelizer::Device, Voxelizer::Cpu}), "voxelizer");
  CLI::Option* volume =
      add_enum(app, "--volume", setup.engine,
               "gather (the default: surfaces gather the light of the surfaces their rays meet through the grid, "
               "docs/method.md section 12) or diffusion (the thesis's: light diffuses cell to cell, sections 2 to 5)",
               names_of({Engine::Gather, Engine::Diffusion}), "volume");
  // Parsed into `kernel` and resolved against --volume once parsing is complete.
  auto kernel = std::make_shared<VolumeKernel>(VolumeKernel::Final);
  CLI::Option* kernel_option = add_enum(
      app, "--kernel", *kernel,
      "the diffusion's kernel: blur, contribution or final (docs/method.md section 3; names --volume diffusion); "
      "directional: the same as --volume gather",
      names_of({VolumeKernel::Blur, VolumeKernel::Contribution, VolumeKernel::Final, VolumeKernel::Directional}),
      "kernel");
  std::vector<std::pair<std::string, CLI::Option*>> gather_only, diffusion_only;
  gather_only.emplace_back("--rays", add_int(app, "--rays", setup.gather.surface_rays,
                                             "the gather volume: cosine-distributed rays per surface cell", 1, 4096,
                                             "1 to 4096")
                                         ->capture_default_str());
  gather_only.emplace_back("--probe-rays", add_int(app, "--probe-rays", setup.gather.probe_rays,
                                                   "the gather volume: rays over the sphere per probe cell", 1, 4096,
                                                   "1 to 4096")
                                               ->capture_default_str());
  gather_only.emplace_back("--lattice-stride",
                           add_int(app, "--lattice-stride", setup.gather.lattice_stride,
                                   "the gather volume: stride of the probe lattice away from surfaces", 2, 64,
                                   "2 to 64")
                               ->capture_default_str());
  diffusion_only.emplace_back("--neighbours", add_converted<int>(
                                                  app, "--neighbours", setup.diffusion.neighbours,
                                                  "the diffusion: 6, 18 or 26 (18 and 26: diagonal sampling)",
                                                  [](const std::string& text) {
                                                    int n = 0;
                                                    if (!CLI::detail::lexical_cast(text, n) ||
                                                        (n != 6 && n != 18 && n != 26)) {
                                                      throw UsageError("--neighbours " + text +
                                                                       ": expected 6, 18 or 26");
                                                    }
                                                    return n;
                                                  },
                                                  "INT")
                                                  ->capture_default_str());
  CLI::Option* preservation = add_float(
      app, "--preservation", setup.diffusion.preservation,
      "the diffusion: light preservation factor f in (0, 1]; 1 means none (default: 1 with --sources surfaces, "
      "0.999 with lights)",
      [](float f) { return f > 0.0f && f <= 1.0f; }, "a value in (0, 1]");
  diffusion_only.emplace_back("--preservation", preservation);
  add_enum(app, "--storage", setup.diffusion.storage, "float or half (the volume's light, or the gather's field)",
           names_of({Storage::Float, Storage::Half}), "storage");
  add_int(app, "--updates", updates,
          "the most steps to run: the gather's bounces, the diffusion's updates (exactly this many without a "
          "tolerance)",
          0, std::numeric_limits<int>::max(), "0 or more (at most 2147483647)")
      ->capture_default_str();
  add_converted<std::optional<float>>(
      app, "--converge", converge,
      "stop once a step changes the light by less than this tolerance (the gather: relative to the largest "
      "radiosity, 1e-4 by default; the diffusion: max |B - A| of an update, none by default)",
      [](const std::string& text) {
        const double t = parse_numbers(text, 1, "--converge", "a positive tolerance")[0];
        if (!(t > 0.0) || t > std::numeric_limits<float>::max()) {
          throw UsageError("--converge " + text + ": expected a positive tolerance");
        }
        return std::optional<float>(static_cast<float>(t));
      },
      "TOL");
  diffusion_only.emplace_back(
      "--visibility", app.add_flag("--visibility", setup.diffusion.visibility,
                                   "the diffusion: the cell visibility extension, less light behind occluders "
                                   "(docs/method.md section 5)"));
  diffusion_only.emplace_back("--visibility-threshold",
                              add_float(
                                  app, "--visibility-threshold", setup.diffusion.visibility_threshold,
                                  "the diffusion: scale the light of cells whose visibility is below this, in [0, 1]",
                                  [](float t) { return t >= 0.0f && t <= 1.0f; }, "a value in [0, 1]")
                                  ->capture_default_str());
  add_light_option(app, lights);
  add_enum(app, "--sources", setup.sources,
           "what the volume's light comes from: surfaces (the light the surfaces reflect: indirect light only) or "
           "lights (the lights themselves: the gather's field of their direct light, the thesis's lights in their "
           "cells)",
           names_of({SourceModel::Lights, SourceModel::Surfaces}), "source model");
  diffusion_only.emplace_back(
      "--bounces", add_int(app, "--bounces", setup.bounce.bounces,
                           "the diffusion with --sources surfaces: reflections carried, each on a settled volume "
                           "(--updates and --converge per bounce); 0: all, by feedback every 16 updates (--updates "
                           "in all)",
                           0, 1000, "0 to 1000")
                       ->capture_default_str());
  diffusion_only.emplace_back(
      "--reach", add_float(
                     app, "--reach", setup.bounce.reach_cells,
                     "the diffusion with --sources surfaces: how far in front of a surface its indirect light is "
                     "read, in cells, at most half way to the next solid cell (0: a fifth of the grid's longest axis)",
                     [](float f) { return f >= 0.0f && f <= 4096.0f; }, "0 to 4096 cells")
                     ->capture_default_str());
  device.add_to(app);
  app.parse_complete_callback([this, volume, kernel, kernel_option, preservation, gather_only, diffusion_only] {
    const bool volume_given = volume->count() > 0;
    if (kernel_option->count() > 0) {
      const Engine named = *kernel == VolumeKernel::Directional ? Engine::Gather : Engine::Diffusion;
      conflict.clear();
      if (volume_given && named != setup.engine) {
        conflict = "--kernel " + to_string(*kernel) + " is " +
                   (named == Engine::Gather ? std::string("the gather volume") : "a kernel of the diffusion") +
                   ": it cannot run with --volume " + to_string(setup.engine);
      } else {
        setup.engine = named;
      }
    }
    setup.diffusion.kernel = *kernel == VolumeKernel::Blur           ? KernelKind::Blur
                             : *kernel == VolumeKernel::Contribution ? KernelKind::Contribution
                                                                     : KernelKind::Final;
    setup.gather.storage = setup.diffusion.storage;
    preservation_given = preservation->count() > 0;
    if (!preservation_given) setup.diffusion.preservation = default_preservation(setup.sources);
    gather_options_given.clear();
    diffusion_options_given.clear();
    for (const auto& [name, option] : gather_only) {
      if (option->count() > 0) gather_options_given.push_back(name);
    }
    for (const auto& [name, option] : diffusion_only) {
      if (option->count() > 0) diffusion_options_given.push_back(name);
    }
  });
}

void SimulationOptions::check_combinations() const {
  if (!conflict.empty()) throw UsageError(conflict);
  const auto listed = [](const std::vector<std::string>& names) {
    std::string text;
    for (std::size_t i = 0; i < names.size(); ++i) text += (i == 0 ? "" : i + 1 == names.size() ? " and " : ", ") + names[i];
    return text;
  };
  if (setup.engine == Engine::Gather && !diffusion_options_given.empty()) {
    throw UsageError(listed(diffusion_options_given) + (diffusion_options_given.size() == 1 ? " is" : " are") +
                     " for the diffusion, not the gather volume: add --volume diffusion (or leave " +
                     (diffusion_options_given.size() == 1 ? "it" : "them") + " out)");
  }
  if (setup.engine == Engine::Diffusion && !gather_options_given.empty()) {
    throw UsageError(listed(gather_options_given) + (gather_options_given.size() == 1 ? " is" : " are") +
                     " for the gather volume, not the diffusion: leave out --volume diffusion (or " +
                     (gather_options_given.size() == 1 ? "it" : "them") + ")");
  }
  setup.validate();
  if (setup.engine == Engine::Diffusion && setup.diffusion.kernel == KernelKind::Blur &&
      setup.diffusion.preservation != 1.0f) {
    std::cerr << "irvol: note: the blur kernel has no preservation factor (docs/method.md section 3, step 1); "
                 "--preservation is ignored\n";
  }
}

float settle_tolerance(std::optional<float> converge, const VolumeSetup& setup) {
  if (converge) return *converge;
  return setup.engine == Engine::Gather && setup.sources == SourceModel::Surfaces ? kGatherDefaultTolerance : 0.0f;
}

float SimulationOptions::tolerance() const { return settle_tolerance(converge, setup); }

namespace {

/// --light replaces the scene's lights, and then its emissive surfaces emit nothing.
void replace_lights(Scene& scene, const std::vector<Light>& lights) {
  if (lights.empty()) return;
  scene.lights = lights;
  for (Material& m : scene.materials) m.emission = glm::vec3(0.0f);
}

}  // namespace

Scene load_scene_with_lights(const std::string& spec, const std::vector<Light>& lights,
                             std::optional<double> time) {
  Scene scene = load_scene(spec, time);
  if (time && scene.animations.empty()) {
    std::cerr << "irvol: note: " << scene.name << " has no animation: --time poses nothing\n";
  } else if (!time && !scene.animations.empty()) {
    double start = scene.animations.front().start, end = scene.animations.front().end;
    for (const SceneAnimation& a : scene.animations) {
      start = std::min(start, a.start);
      end = std::max(end, a.end);
    }
    std::cerr << "irvol: note: " << scene.name << " has " << scene.animations.size()
              << (scene.animations.size() == 1 ? " animation" : " animations") << " (" << start << " to " << end
              << " s), left in the rest pose: --time SECONDS poses them\n";
  }
  // The scene's own facing warning is about its own lights: with --light it is made again for those.
  const std::string facing = lights_facing_report(scene);
  for (const std::string& w : scene.warnings) {
    if (!lights.empty() && w == facing) continue;
    std::cerr << "irvol: warning: " << scene.name << ": " << w << "\n";
  }
  if (!lights.empty()) {
    if (has_emissive_surfaces(scene)) {
      std::cerr << "irvol: note: --light replaces the scene's lights: its emissive surfaces emit nothing\n";
    }
    replace_lights(scene, lights);
    const std::string given_facing = lights_facing_report(scene);
    if (!given_facing.empty()) std::cerr << "irvol: warning: " << scene.name << ": " << given_facing << "\n";
  }
  return scene;
}

void check_output_extension(const std::string& file, const std::string& option, const std::string& extension) {
  std::string given = std::filesystem::path(file).extension().string();
  std::transform(given.begin(), given.end(), given.begin(), [](unsigned char c) { return std::tolower(c); });
  if (given != extension) {
    throw UsageError(option + " " + file + ": irvol writes " + extension.substr(1) + " there; name the file *" +
                     extension);
  }
}

void ensure_parent_writable(const std::string& file) {
  const std::filesystem::path parent = std::filesystem::path(file).parent_path();
  if (!parent.empty()) ensure_writable_directory(parent);
}

Volume prepare_volume(const SimulationOptions& o) {
  Scene scene = load_scene_with_lights(o.scene, o.lights, o.time);
  check_has_surface(scene);
  // The grid is fitted inside the Volume; a scene it cannot fit is refused there before the device opens.
  o.setup.validate();
  VolumeSetup setup = o.setup;
  if (o.time && !scene.animations.empty()) setup.bounds = animation_bounds(o.scene);
  Volume volume(std::move(scene), o.device.open(), setup);
  for (const std::string& note : volume.notes()) std::cerr << "irvol: " << note << "\n";
  return volume;
}

VolumeRun run_volume(Volume& volume, const SimulationOptions& o) { return volume.settle(o.tolerance(), o.updates); }

Scene load_posed_scene(const SimulationOptions& options, double time) {
  Scene posed = load_scene(options.scene, time);
  replace_lights(posed, options.lights);
  return posed;
}

void PlaybackOptions::add_to(CLI::App& app) {
  add_int(app, "--frames", frames,
          "play the scene's animations for N frames from --time (default 0), moving the volume each frame "
          "incrementally, then settle at the last frame (--converge/--updates)",
          1, 1000000, "1 to 1000000 frames");
  add_double(
      app, "--fps", fps, "frames per second of animation time with --frames",
      [](double v) { return v > 0.0 && v <= 1e6; }, "a frame rate above 0, at most 1e6");
  add_converted<std::optional<int>>(
      app, "--updates-per-frame", updates_per_frame,
      "the diffusion's updates per frame with --frames (default " + std::to_string(kDefaultUpdatesPerFrame) +
          "; the gather volume runs one bounce a frame)",
      [](const std::string& text) {
        const double v = parse_numbers(text, 1, "--updates-per-frame", "1 to 100000 updates")[0];
        if (!(v >= 1.0 && v <= 100000.0) || v != static_cast<double>(static_cast<int>(v))) {
          throw UsageError("--updates-per-frame " + text + ": expected 1 to 100000 updates");
        }
        return std::optional<int>(static_cast<int>(v));
      },
      "K");
}

void PlaybackOptions::check(const SimulationOptions& simulation, const CLI::App& app) const {
  if (frames == 0) {
    for (const char* name : {"--fps", "--updates-per-frame"}) {
      if (app.count(name) > 0) throw UsageError(std::string(name) + " needs --frames N (the frames to play)");
    }
    return;
  }
  if (updates_per_frame && simulation.setup.engine == Engine::Gather) {
    throw UsageError("--updates-per-frame is for the diffusion, not the gather volume (it runs one bounce a frame): "
                     "add --volume diffusion (or leave it out)");
  }
  const double last = time_of(simulation, frames - 1);
  if (!std::isfinite(last)) throw UsageError("--frames " + std::to_string(frames) + " at --fps ends at no finite time");
}

double PlaybackOptions::time_of(const SimulationOptions& simulation, int frame) const {
  return simulation.time.value_or(0.0) + static_cast<double>(frame) / fps;
}

std::vector<PlayedFrame> play_frames(Volume& volume, const SimulationOptions& simulation,
                                     const PlaybackOptions& playback,
                                     const std::function<void(const PlayedFrame&)>& on_frame) {
  std::vector<PlayedFrame> played;
  const int steps = volume.engine() == Engine::Gather
                        ? 1
                        : playback.updates_per_frame.value_or(PlaybackOptions::kDefaultUpdatesPerFrame);
  for (int k = 0; k < playback.frames; ++k) {
    PlayedFrame frame;
    frame.frame = k;
    frame.time = playback.time_of(simulation, k);
    if (k > 0) frame.update = volume.update_geometry(load_posed_scene(simulation, frame.time));
    frame.step = volume.advance(steps);
    played.push_back(frame);
    if (on_frame) on_frame(played.back());
  }
  return played;
}

std::string frames_json(const Volume& volume, const std::vector<PlayedFrame>& frames, const PlaybackOptions& playback,
                        double preparation_seconds) {
  nlohmann::json list = nlohmann::json::array();
  for (const PlayedFrame& f : frames) {
    const GeometryUpdate& u = f.update;
    list.push_back({{"frame", f.frame},
                    {"time", f.time},
                    {"trianglesMoved", u.triangles_moved},
                    {"cellsVoxelized", u.cells_voxelized},
                    {"cellsChanged", u.cells_changed},
                    {"surfaceCells", u.surface_cells},
                    {"surfaceCellsChanged", u.surface_cells_changed},
                    {"directLightCells", u.direct_cells},
                    {"rays", u.rays},
                    {"raysRetraced", u.rays_traced},
                    {"lightsChanged", u.lights_changed},
                    {"steps", f.step.convergence.updates},
                    {"seconds",
                     {{"voxels", u.voxel_seconds},
                      {"surfaceCells", u.surface_seconds},
                      {"directLight", u.direct_seconds},
                      {"rays", u.ray_seconds},
                      {"update", u.seconds},
                      {"step", f.step.seconds},
                      {"frame", u.seconds + f.step.seconds}}}});
  }
  const nlohmann::json out = {{"format", "irvol-frames-1"},
                              {"scene", volume.scene().name},
                              {"volume", to_string(volume.engine())},
                              {"fps", playback.fps},
                              {"frameCount", frames.size()},
                              {"stepsPerFrameMeaning", volume.engine() == Engine::Gather ? "gather bounces"
                                                                                         : "diffusion updates"},
                              {"preparationSeconds", preparation_seconds},
                              {"frames", list}};
  return out.dump(1) + "\n";
}

}  // namespace irvol::cli
