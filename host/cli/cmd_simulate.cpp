#include <chrono>
#include <filesystem>
#include <iostream>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "simulation_options.hpp"
#include "slices.hpp"

namespace irvol::cli {

namespace {

nlohmann::json vec_json(const glm::vec3& v) { return {v.x, v.y, v.z}; }
nlohmann::json ivec_json(const glm::ivec3& v) { return {v.x, v.y, v.z}; }

struct SimulateOptions {
  SimulationOptions simulation;
  std::string out;
  std::string png;
};

/// grid.json: everything an independent reader needs to interpret light.npy and solid.npy.
nlohmann::json grid_json(const PreparedSimulation& prepared, const SimulationOptions& o, const RunReport& report,
                         double total_seconds) {
  const Simulation& sim = *prepared.simulation;
  const SimulationParams& params = sim.params();
  const GridSpec& grid = prepared.grid;
  std::size_t solid_cells = 0;
  for (std::uint8_t s : prepared.solid) solid_cells += s;
  nlohmann::json j;
  j["format"] = "irvol-grid-1";
  j["scene"] = prepared.scene.name;
  j["triangles"] = prepared.scene.triangle_count();
  j["dims"] = ivec_json(grid.dims);
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) {
    rows.push_back({grid.grid_to_world[0][r], grid.grid_to_world[1][r], grid.grid_to_world[2][r], grid.grid_to_world[3][r]});
  }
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
  j["visibility"] = params.visibility;
  if (params.visibility) j["visibilityThreshold"] = params.visibility_threshold;
  j["updates"] = report.convergence.updates;
  if (o.converge > 0.0f) {
    j["convergence"] = {{"tolerance", o.converge}, {"maxUpdates", o.updates}, {"converged", report.convergence.converged},
                        {"lastChange", report.convergence.last_change}};
  }
  nlohmann::json lights = nlohmann::json::array();
  for (const LightPlacement& p : sim.light_placements()) {
    nlohmann::json l = {{"index", p.light}, {"name", prepared.scene.lights[static_cast<std::size_t>(p.light)].name},
                        {"position", vec_json(p.position)}, {"color", vec_json(p.color)}, {"injected", p.injected}};
    l["cell"] = p.injected ? ivec_json(p.cell) : nlohmann::json(nullptr);
    if (!p.note.empty()) l["note"] = p.note;
    lights.push_back(l);
  }
  j["lights"] = lights;
  const DeviceInfo& info = sim.device_info();
  j["device"] = {{"name", info.name}, {"platform", info.platform_name}, {"type", info.type},
                 {"driver", info.driver_version},
                 {"index", std::to_string(info.platform_index) + "." + std::to_string(info.device_index)}};
  j["timings"] = {{"totalSeconds", total_seconds},
                  {"voxelizeSeconds", prepared.voxelize_seconds},
                  {"simulateSeconds", report.seconds},
                  {"cellUpdatesPerSecond", report.cell_updates_per_second}};
  return j;
}

int run_simulate(const SimulateOptions& options) {
  const auto started = std::chrono::steady_clock::now();
  const SimulationOptions& o = options.simulation;
  o.validate();
  // Refuse an unwritable output before doing any work.
  if (!options.out.empty()) ensure_writable_directory(options.out);
  if (!options.png.empty()) {
    const std::filesystem::path parent = std::filesystem::path(options.png).parent_path();
    if (!parent.empty()) ensure_writable_directory(parent);
  }

  PreparedSimulation prepared = prepare_simulation(o);
  const RunReport report = run_updates(prepared, o);
  const std::vector<float> light = prepared.simulation->download_light();

  const GridSpec& grid = prepared.grid;
  const auto nx = static_cast<std::size_t>(grid.dims.x);
  const auto ny = static_cast<std::size_t>(grid.dims.y);
  const auto nz = static_cast<std::size_t>(grid.dims.z);
  if (!options.out.empty()) {
    const std::filesystem::path dir(options.out);
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    write_file_atomic(dir / "light.npy", npy_bytes(light, {nz, ny, nx, 3}));
    write_file_atomic(dir / "solid.npy", npy_bytes(prepared.solid, {nz, ny, nx}));
    if (prepared.simulation->params().visibility) {
      write_file_atomic(dir / "visibility.npy", npy_bytes(prepared.simulation->download_visibility(), {nz, ny, nx}));
      write_file_atomic(dir / "nearest.npy", npy_bytes(prepared.simulation->download_nearest(), {nz, ny, nx}));
    }
    write_file_atomic(dir / "grid.json", grid_json(prepared, o, report, total).dump(2) + "\n");
  }
  if (!options.png.empty()) {
    glm::ivec3 focus = grid.dims / 2;
    for (const LightPlacement& p : prepared.simulation->light_placements()) {
      if (p.injected) {
        focus = p.cell;
        break;
      }
    }
    const std::vector<float> visibility =
        prepared.simulation->params().visibility ? prepared.simulation->download_visibility() : std::vector<float>{};
    write_file_atomic(options.png, png_bytes(light_slices_image(grid, light, prepared.solid, focus, visibility)));
  }
  std::cout << summary_line(prepared, o, report) << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_simulate_command(CLI::App& app) {
  auto options = std::make_shared<SimulateOptions>();
  CLI::App* cmd = app.add_subcommand("simulate", "voxelize a scene, diffuse its lights through the grid, write the volume");
  options->simulation.add_to(*cmd);
  cmd->add_option("--out", options->out, "directory for light.npy, solid.npy and grid.json");
  cmd->add_option("--png", options->png, "write false-colour slices of the light to this PNG");
  return [options] { return run_simulate(*options); };
}

}  // namespace irvol::cli
