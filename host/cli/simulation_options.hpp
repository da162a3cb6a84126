// The options every simulating subcommand shares (simulate, render, view, compare), and the steps they all
// take: load the scene, fit the grid, voxelize, create the simulation, run the updates.
#pragma once
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <glm/vec3.hpp>

#include "commands.hpp"
#include "irvol/directional.hpp"
#include "irvol/simulation.hpp"
#include "irvol/surface_sources.hpp"

namespace irvol::cli {

/// Which voxelizer makes the solid mask: voxelize_on_device (OpenCL) or voxelize_reference (the CPU).
enum class Voxelizer { Device, Cpu };
/// "device", "cpu" (the --voxelizer names, and what grid.json records).
std::string to_string(Voxelizer voxelizer);

/// What --kernel names: one of the diffusion's kernels (docs/method.md section 3, run by Simulation) or the
/// directional volume (section 12, run by DirectionalVolume).
enum class VolumeKernel { Blur, Contribution, Final, Directional };
/// "blur", "contribution", "final", "directional".
std::string to_string(VolumeKernel kernel);

/// Scene, grid, voxelizer, kernel and run options, with their command-line defaults; each is typed and checked
/// when parsed (a bad value is a parse error naming the option and what it expects).
struct SimulationOptions {
  std::string scene = "builtin:cornell";
  int resolution = 64;             ///< 3 to 16384; ignored when `grid` is set
  std::optional<glm::ivec3> grid;  ///< --grid NX,NY,NZ: the exact size, 3 to 16384 each
  bool fill_interior = false;
  Voxelizer voxelizer = Voxelizer::Device;
  VolumeKernel kernel = VolumeKernel::Final;  ///< --kernel; params.kernel is the diffusion's (final for directional)
  DirectionalOptions directional_options;     ///< --rays, --probe-rays, --lattice-stride (storage: --storage)
  bool directional() const { return kernel == VolumeKernel::Directional; }
  SimulationParams params;  ///< --neighbours, --preservation, --storage, --visibility[-threshold]
  /// Whether --preservation was given; without it, params.preservation is default_preservation(sources).
  bool preservation_given = false;
  int updates = 600;          ///< 0 or more; the maximum, with --converge
  float converge = -1.0f;     ///< a positive tolerance, or -1: run exactly `updates`
  std::vector<Light> lights;  ///< --light [TYPE:]VALUES (named "light 0", "light 1", ...): replace the scene's
  SourceModel sources = SourceModel::Surfaces;  ///< --sources lights|surfaces (surfaces: closer to radiosity)
  BounceOptions bounce;                         ///< --bounces N (0: until the reflected power settles)
  DeviceFlags device;

  /// Registers the options (and the SCENE positional) on a subcommand.
  void add_to(CLI::App& app);
  /// Says on stderr which given options the others make meaningless (--preservation with the blur kernel).
  void note_ignored() const;
};

/// A simulation ready to run: the scene, its grid and solid mask, and the device-resident volume.
struct PreparedSimulation {
  Scene scene;
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  std::unique_ptr<Simulation> simulation;
  std::optional<Device> device;  ///< the device the simulation runs on (set by prepare_simulation)
  double voxelize_seconds = 0.0;
  /// The lights the sources came from: the scene's punctual lights, then its emissive surfaces' pieces
  /// (direct_lights()); the light placements and grid.json index into it.
  std::vector<Light> lights;
  /// With --sources surfaces (and with --kernel directional): the surface cells, their direct light and radiosity.
  std::unique_ptr<SurfaceSources> surfaces;
  /// With --kernel directional: the directional volume (its field is what the run computes).
  std::unique_ptr<DirectionalVolume> directional;
};

/// Loads a scene ("builtin:NAME" or a glTF path), prints its warnings to stderr, and replaces its lights by
/// `lights` when any are given: then its emissive surfaces emit nothing either (said on stderr), so that the
/// lights given are the only light.
Scene load_scene_with_lights(const std::string& spec, const std::vector<Light>& lights);

/// Adds --light (repeatable): each "[point:]x,y,z,r,g,b", "spot:x,y,z,dx,dy,dz,r,g,b,inner,outer" (degrees) or
/// "directional:dx,dy,dz,r,g,b", point and spot optionally ending in ",range=R", parsed into a Light named
/// "light N", N from 0 in order.
void add_light_option(CLI::App& app, std::vector<Light>& lights);

/// Refuses, before any work, an output file whose directory cannot be created or written (IoError).
void ensure_parent_writable(const std::string& file);

/// Loads, fits, voxelizes and uploads; prints scene warnings and light placement notes to stderr.
PreparedSimulation prepare_simulation(const SimulationOptions& options);

/// What running the updates did.
struct RunReport {
  ConvergenceReport convergence;  ///< updates run, over all bounces (and the last one's convergence, with --converge)
  BounceReport bounces;           ///< with surfaces: the bounces run
  double seconds = 0.0;           ///< wall clock around the updates, device queue drained
  double cell_updates_per_second = 0.0;
};

/// Runs the updates the options ask for.
RunReport run_updates(PreparedSimulation& prepared, const SimulationOptions& options);

/// Runs the directional volume: with `surfaces_model`, the radiosity from `sources`' direct light, bounced until a
/// bounce changes it by less than --converge (relative; 1e-4 without it), at most --updates bounces; else the
/// lights' field. `convergence.updates` counts the bounces.
RunReport run_directional(DirectionalVolume& volume, const SurfaceSources& sources, const std::vector<Light>& lights,
                          bool surfaces_model, const SimulationOptions& options);

/// The directional volume's settle tolerance: --converge, or 1e-4 without it.
float directional_tolerance(const SimulationOptions& options);

/// "irvol: SCENE on DEVICE: grid NXxNYxNZ, N updates (...) in S s: R cell updates/s"
std::string summary_line(const PreparedSimulation& prepared, const SimulationOptions& options, const RunReport& report);

}  // namespace irvol::cli
