// The options every simulating subcommand shares (simulate now; render and view later), and the steps they
// all take: load the scene, fit the grid, voxelize, create the simulation, run the updates.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "commands.hpp"
#include "irvol/simulation.hpp"

namespace irvol::cli {

/// Scene, grid, voxelizer, kernel and run options, with their command-line defaults.
struct SimulationOptions {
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
  float converge = -1.0f;  ///< -1: run exactly `updates`
  bool visibility = false;
  float visibility_threshold = 0.5f;
  std::vector<std::string> lights;
  DeviceOptions device;

  /// Registers the options (and the SCENE positional) on a subcommand.
  void add_to(CLI::App& app);
  /// The kernel parameters; throws UsageError naming a bad value.
  SimulationParams params() const;
  /// Throws UsageError on any bad value, before anything is loaded or allocated.
  void validate() const;
};

/// A simulation ready to run: the scene, its grid and solid mask, and the device-resident volume.
struct PreparedSimulation {
  Scene scene;
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  std::unique_ptr<Simulation> simulation;
  double voxelize_seconds = 0.0;
};

/// Loads a scene ("builtin:NAME" or a glTF path), prints its warnings to stderr, and replaces its lights by
/// `lights` ("x,y,z,r,g,b" each) when any are given; throws UsageError naming a bad light.
Scene load_scene_with_lights(const std::string& spec, const std::vector<std::string>& lights);

/// Loads, fits, voxelizes and uploads; prints scene warnings and light placement notes to stderr.
PreparedSimulation prepare_simulation(const SimulationOptions& options);

/// What running the updates did.
struct RunReport {
  ConvergenceReport convergence;  ///< updates run (and convergence, with --converge)
  double seconds = 0.0;           ///< wall clock around the updates, device queue drained
  double cell_updates_per_second = 0.0;
};

/// Runs the updates the options ask for.
RunReport run_updates(PreparedSimulation& prepared, const SimulationOptions& options);

/// "irvol: SCENE on DEVICE: grid NXxNYxNZ, N updates (...) in S s: R cell updates/s"
std::string summary_line(const PreparedSimulation& prepared, const SimulationOptions& options, const RunReport& report);

}  // namespace irvol::cli
