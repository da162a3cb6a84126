#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include <glm/gtc/type_ptr.hpp>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "irvol/simulation.hpp"
#include "irvol/voxelize.hpp"
#include "slices.hpp"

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

nlohmann::json vec_json(const glm::vec3& v) { return {v.x, v.y, v.z}; }
nlohmann::json ivec_json(const glm::ivec3& v) { return {v.x, v.y, v.z}; }

struct SimulateOptions {
  std::string scene = "builtin:cornell";
  int resolution = 64;
  std::string grid;
  bool fill_interior = false;
  std::string voxelizer = "device";
  std::string kernel = "final";
  int neighbours = 26;
  float preservation = 0.999f;
  std::string storage = "float";
  int updates = 600;
  float converge = -1.0f;
  std::vector<std::string> lights;
  std::string out;
  std::string png;
  DeviceOptions device;
};

int run_simulate(const SimulateOptions& o) {
  using clock = std::chrono::steady_clock;
  const auto seconds_since = [](clock::time_point t) { return std::chrono::duration<double>(clock::now() - t).count(); };
  const auto started = clock::now();

  SimulationParams params;
  params.kernel = parse_kernel(o.kernel);
  params.neighbours = o.neighbours;
  params.preservation = o.preservation;
  params.storage = parse_storage(o.storage);
  params.validate();
  if (o.updates < 0) throw UsageError("--updates " + std::to_string(o.updates) + ": expected 0 or more");
  if (o.converge == 0.0f || (o.converge < 0.0f && o.converge != -1.0f) || !std::isfinite(o.converge)) {
    throw UsageError("--converge " + std::to_string(o.converge) + ": expected a positive tolerance");
  }
  if (o.voxelizer != "device" && o.voxelizer != "cpu") {
    throw UsageError("--voxelizer '" + o.voxelizer + "': expected device or cpu");
  }
  if (o.resolution < 3 || o.resolution > kMaxCellsPerAxis) {
    throw UsageError("--resolution " + std::to_string(o.resolution) + ": expected 3 to 16384 cells");
  }
  std::vector<PointLight> cli_lights;
  for (std::size_t l = 0; l < o.lights.size(); ++l) cli_lights.push_back(parse_light(o.lights[l], l));
  if (params.kernel == KernelKind::Blur && params.preservation != 1.0f) {
    std::cerr << "irvol: note: the blur kernel has no preservation factor (METHOD.md 3.1); --preservation is ignored\n";
  }
  // Refuse an unwritable output before doing any work.
  if (!o.out.empty()) ensure_writable_directory(o.out);
  if (!o.png.empty()) {
    const std::filesystem::path parent = std::filesystem::path(o.png).parent_path();
    if (!parent.empty()) ensure_writable_directory(parent);
  }

  Scene scene = load_scene(o.scene);
  for (const std::string& w : scene.warnings) std::cerr << "irvol: warning: " << scene.name << ": " << w << "\n";
  if (!cli_lights.empty()) scene.lights = cli_lights;
  if (scene.triangle_count() == 0) throw SceneError(scene.name + ": the scene has no triangles to voxelize");

  const GridSpec grid = o.grid.empty() ? fit_grid(scene.bounds(), o.resolution) : fit_grid_dims(scene.bounds(), parse_grid(o.grid));

  Device device = Device::open(o.device.selection());
  Simulation::check_fits(device, grid, params);

  const auto voxelize_started = clock::now();
  std::vector<std::uint8_t> solid =
      o.voxelizer == "device" ? voxelize_on_device(device, scene, grid) : voxelize_reference(scene, grid);
  if (o.fill_interior) fill_interior(solid, grid.dims);
  const double voxelize_seconds = seconds_since(voxelize_started);

  Simulation sim(device, grid, solid, params);
  sim.set_lights(scene.lights);
  sim.reset();
  for (const LightPlacement& p : sim.light_placements()) {
    if (!p.note.empty()) std::cerr << "irvol: light " << p.light << ": " << p.note << "\n";
  }

  const auto simulate_started = clock::now();
  ConvergenceReport convergence;
  if (o.converge > 0.0f) {
    convergence = sim.run_until_converged(o.converge, o.updates);
  } else {
    sim.step(o.updates);
    convergence.updates = o.updates;
  }
  sim.finish();
  const double simulate_seconds = seconds_since(simulate_started);
  const std::vector<float> light = sim.download_light();

  const double cells = static_cast<double>(grid.cell_count());
  const double rate = simulate_seconds > 0.0 ? cells * convergence.updates / simulate_seconds : 0.0;
  std::size_t solid_cells = 0;
  for (std::uint8_t s : solid) solid_cells += s;

  const auto nx = static_cast<std::size_t>(grid.dims.x);
  const auto ny = static_cast<std::size_t>(grid.dims.y);
  const auto nz = static_cast<std::size_t>(grid.dims.z);
  if (!o.out.empty()) {
    const std::filesystem::path dir(o.out);
    nlohmann::json j;
    j["format"] = "irvol-grid-1";
    j["scene"] = scene.name;
    j["triangles"] = scene.triangle_count();
    j["dims"] = ivec_json(grid.dims);
    nlohmann::json rows = nlohmann::json::array();
    for (int r = 0; r < 4; ++r) rows.push_back({grid.grid_to_world[0][r], grid.grid_to_world[1][r], grid.grid_to_world[2][r], grid.grid_to_world[3][r]});
    j["gridToWorld"] = rows;
    j["cellSize"] = grid.cell_size;
    j["solidCells"] = solid_cells;
    j["fillInterior"] = o.fill_interior;
    j["voxelizer"] = o.voxelizer;
    j["kernel"] = to_string(params.kernel);
    j["neighbours"] = params.neighbours;
    j["preservation"] = params.preservation;
    j["preservationApplied"] = params.kernel != KernelKind::Blur;
    j["storage"] = to_string(params.storage);
    j["updates"] = convergence.updates;
    if (o.converge > 0.0f) {
      j["convergence"] = {{"tolerance", o.converge}, {"maxUpdates", o.updates}, {"converged", convergence.converged},
                          {"lastChange", convergence.last_change}};
    }
    nlohmann::json lights = nlohmann::json::array();
    for (const LightPlacement& p : sim.light_placements()) {
      nlohmann::json l = {{"index", p.light}, {"name", scene.lights[static_cast<std::size_t>(p.light)].name},
                          {"position", vec_json(p.position)}, {"color", vec_json(p.color)}, {"injected", p.injected}};
      l["cell"] = p.injected ? ivec_json(p.cell) : nlohmann::json(nullptr);
      if (!p.note.empty()) l["note"] = p.note;
      lights.push_back(l);
    }
    j["lights"] = lights;
    const DeviceInfo& info = sim.device_info();
    j["device"] = {{"name", info.name}, {"platform", info.platform_name}, {"type", info.type},
                   {"driver", info.driver_version}, {"index", std::to_string(info.platform_index) + "." + std::to_string(info.device_index)}};
    j["timings"] = {{"totalSeconds", seconds_since(started)},
                    {"voxelizeSeconds", voxelize_seconds},
                    {"simulateSeconds", simulate_seconds},
                    {"cellUpdatesPerSecond", rate}};
    write_file_atomic(dir / "light.npy", npy_bytes(light, {nz, ny, nx, 3}));
    write_file_atomic(dir / "solid.npy", npy_bytes(solid, {nz, ny, nx}));
    write_file_atomic(dir / "grid.json", j.dump(2) + "\n");
  }
  if (!o.png.empty()) {
    glm::ivec3 focus = grid.dims / 2;
    for (const LightPlacement& p : sim.light_placements()) {
      if (p.injected) {
        focus = p.cell;
        break;
      }
    }
    write_file_atomic(o.png, png_bytes(light_slices_image(grid, light, solid, focus)));
  }

  std::ostringstream summary;
  summary << "irvol: " << scene.name << " on " << sim.device_info().name << ": grid " << grid.dims.x << "x"
          << grid.dims.y << "x" << grid.dims.z << ", " << convergence.updates << " updates ("
          << to_string(params.kernel) << ", " << params.neighbours << " neighbours, f=" << params.preservation << ", "
          << to_string(params.storage);
  if (o.converge > 0.0f) summary << (convergence.converged ? ", converged" : ", not converged") << " at change " << convergence.last_change;
  summary << ") in " << std::fixed << std::setprecision(3) << simulate_seconds << " s: " << std::scientific
          << std::setprecision(3) << rate << " cell updates/s";
  std::cout << summary.str() << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_simulate_command(CLI::App& app) {
  auto options = std::make_shared<SimulateOptions>();
  CLI::App* cmd = app.add_subcommand("simulate", "voxelize a scene, diffuse its lights through the grid, write the volume");
  cmd->add_option("scene", options->scene, "glTF file (.gltf/.glb) or builtin:cornell / builtin:corridor")
      ->capture_default_str();
  cmd->add_option("--resolution", options->resolution, "cells along the longest axis, padding included")->capture_default_str();
  cmd->add_option("--grid", options->grid, "exact grid size NX,NY,NZ (instead of --resolution)");
  cmd->add_flag("--fill-interior", options->fill_interior, "mark the inside of closed models solid");
  cmd->add_option("--voxelizer", options->voxelizer, "device (OpenCL) or cpu")->capture_default_str();
  cmd->add_option("--kernel", options->kernel, "blur, contribution or final (METHOD.md section 3)")->capture_default_str();
  cmd->add_option("--neighbours", options->neighbours, "6, 18 or 26 (18 and 26: diagonal sampling)")->capture_default_str();
  cmd->add_option("--preservation", options->preservation, "light preservation factor f in (0, 1]; 1 means none")
      ->capture_default_str();
  cmd->add_option("--storage", options->storage, "float or half")->capture_default_str();
  cmd->add_option("--updates", options->updates, "updates to run (the maximum, with --converge)")->capture_default_str();
  cmd->add_option("--converge", options->converge, "stop once max |B - A| of an update falls below this tolerance");
  cmd->add_option("--light", options->lights, "x,y,z,r,g,b: a point light (replaces the scene's; repeatable)");
  cmd->add_option("--out", options->out, "directory for light.npy, solid.npy and grid.json");
  cmd->add_option("--png", options->png, "write false-colour slices of the light to this PNG");
  options->device.add_to(*cmd);
  return [options] { return run_simulate(*options); };
}

}  // namespace irvol::cli
