#include <chrono>
#include <iostream>

#include "commands.hpp"
#include "irvol/grid_file.hpp"
#include "irvol/io.hpp"
#include "simulation_options.hpp"
#include "slices.hpp"

namespace irvol::cli {

namespace {

struct SimulateOptions {
  SimulationOptions simulation;
  std::string out;
  std::string png;
};

int run_simulate(const SimulateOptions& options) {
  const auto started = std::chrono::steady_clock::now();
  const SimulationOptions& o = options.simulation;
  o.note_ignored();
  // Refuse an unwritable output before doing any work.
  if (!options.out.empty()) ensure_writable_directory(options.out);
  if (!options.png.empty()) ensure_parent_writable(options.png);

  PreparedSimulation prepared = prepare_simulation(o);
  const RunReport report = run_updates(prepared, o);
  // The directional volume's scalar is its c0: the irradiance averaged over all normal directions.
  const std::vector<float> light = prepared.directional ? prepared.directional->download_mean_irradiance()
                                                        : prepared.simulation->download_light();

  const GridSpec& grid = prepared.grid;
  if (!options.out.empty()) {
    GridRun run;
    run.voxelizer = to_string(o.voxelizer);
    run.fill_interior = o.fill_interior;
    run.convergence = report.convergence;
    run.tolerance = o.converge > 0.0f ? o.converge : 0.0f;
    run.max_updates = o.updates;
    run.total_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    run.voxelize_seconds = prepared.voxelize_seconds;
    run.simulate_seconds = report.seconds;
    run.cell_updates_per_second = report.cell_updates_per_second;
    run.lights = prepared.lights;
    run.sources = o.sources;
    run.bounces = o.bounce.bounces;
    run.gathers = report.bounces.gathers;
    run.rebalances = report.bounces.rebalances;
    run.balanced = report.bounces.balanced;
    run.reach_cells = o.bounce.reach_cells > 0.0f ? o.bounce.reach_cells : default_reach_cells(prepared.grid);
    run.surfaces = prepared.surfaces.get();
    run.directional = prepared.directional.get();
    write_grid_files(options.out, prepared.scene, *prepared.simulation, light, run);
  }
  if (!options.png.empty()) {
    glm::ivec3 focus = grid.dims / 2;
    for (const LightPlacement& p : prepared.simulation->light_placements()) {
      if (p.injected) {
        focus = p.cell;
        break;
      }
    }
    if (prepared.directional) {
      for (std::size_t l = 0; l < prepared.lights.size(); ++l) {
        const glm::ivec3 c = glm::ivec3(glm::floor(grid.world_to_grid(prepared.lights[l].position)));
        // Emitter pieces lie on their surface, in solid cells: the slices go through a light in the open, if any.
        if (grid.inside(c.x, c.y, c.z) && prepared.lights[l].type != LightType::Directional &&
            prepared.solid[grid.index(c.x, c.y, c.z)] == 0) {
          focus = c;
          break;
        }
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
  CLI::App* cmd =
      app.add_subcommand("simulate", "voxelize a scene, diffuse its lights through the grid, write the volume");
  options->simulation.add_to(*cmd);
  cmd->add_option("--out", options->out, "directory for light.npy, solid.npy and grid.json");
  cmd->add_option("--png", options->png, "write false-colour slices of the light to this PNG");
  return [options] { return run_simulate(*options); };
}

}  // namespace irvol::cli
