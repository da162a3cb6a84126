// The irradiance volume of a scene on a device: irvol's face to every program (the CLI, the viewer, compare, the
// tests). A scene, a device and a VolumeSetup prepare it: the grid is fitted and voxelized, the surface cells and
// their direct light found, and one of two engines carries the light through the grid:
// - Engine::Gather (the default, docs/method.md section 12): surface cells gather the radiosity their rays meet
//   through the grid, bounce after bounce, and the open cells hold the irradiance of every normal direction
//   (SH L1 per cell). Deterministic; settles in a few dozen bounces.
// - Engine::Diffusion (the thesis's, sections 2 to 5 and 11): light diffuses cell to cell by the blur,
//   contribution or final kernel, from the lights in their cells or from the surfaces' reflected light.
// Both engines share the surface cells and their direct light (SurfaceSources).
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/device.hpp"
#include "irvol/gather.hpp"
#include "irvol/grid.hpp"
#include "irvol/scene.hpp"
#include "irvol/simulation.hpp"
#include "irvol/surface_sources.hpp"

namespace irvol {

/// What carries the light through the grid.
enum class Engine { Gather, Diffusion };
/// "gather", "diffusion".
std::string to_string(Engine engine);

/// Which voxelizer makes the solid mask: voxelize_on_device (OpenCL) or voxelize_reference (the CPU).
enum class Voxelizer { Device, Cpu };
/// "device", "cpu".
std::string to_string(Voxelizer voxelizer);

/// How a volume is prepared and what its engine runs.
struct VolumeSetup {
  int resolution = 64;             ///< cells along the scene's longest axis, 3 to 16384; unused when `grid` is set
  std::optional<glm::ivec3> grid;  ///< the exact size, 3 to 16384 each
  /// The region the grid is fitted to; without it the scene's bounds. A scene that moves needs the bounds of all
  /// its poses (animation_bounds), so that every pose is voxelized into the same grid.
  std::optional<Bounds> bounds;
  bool fill_interior = false;      ///< mark the inside of closed models solid
  Voxelizer voxelizer = Voxelizer::Device;
  Engine engine = Engine::Gather;
  /// The diffusion's kernel, neighbours, preservation, storage and visibility extension.
  SimulationParams diffusion;
  /// The gather volume's rays, probe rays, lattice stride and field storage.
  GatherOptions gather;
  /// What the volume's light comes from: the surfaces' reflected light (indirect only) or the lights.
  SourceModel sources = SourceModel::Surfaces;
  /// The diffusion's bounces with surfaces sources (the gather always carries all of them).
  BounceOptions bounce;

  /// Throws UsageError naming the option combination that cannot run (the visibility extension with the gather
  /// volume or with surfaces sources).
  void validate() const;
};

/// What settle() or advance() did.
struct VolumeRun {
  /// Steps run (the diffusion's updates, the gather's bounces) and, with a tolerance, the last step's change.
  ConvergenceReport convergence;
  float tolerance = 0.0f;  ///< > 0: settled to it (relative for the gather, absolute for the diffusion)
  int max_steps = 0;
  BounceReport bounces;  ///< the diffusion with surfaces sources: its bounces
  double seconds = 0.0;  ///< wall clock, device queue drained
  double gather_seconds = 0.0;  ///< advance() of the diffusion with surfaces: of it, the gather from the volume
  /// The diffusion: cells x updates per second; the gather: 0.
  double cell_updates_per_second = 0.0;
};

/// What update_geometry() did.
struct GeometryUpdate {
  std::size_t triangles_moved = 0;
  std::size_t cells_voxelized = 0;  ///< cells of the bricks voxelized again
  std::size_t cells_changed = 0;    ///< cells whose solidity changed
  std::size_t surface_cells = 0;    ///< after the update
  std::size_t surface_cells_changed = 0;  ///< new, gone or changed surface cells
  std::size_t direct_cells = 0;     ///< surface cells whose direct light was computed again
  std::size_t rays = 0;             ///< the gather's ray tables: rays, and of them traced again
  std::size_t rays_traced = 0;
  bool lights_changed = false;      ///< the punctual lights or the emissive surfaces moved
  double voxel_seconds = 0.0;       ///< re-voxelizing, filling and comparing the mask
  double surface_seconds = 0.0;     ///< the surface cells found again in the changed region
  double direct_seconds = 0.0;      ///< their direct light
  double ray_seconds = 0.0;         ///< the gather's tables updated (or the diffusion's mask replaced)
  double seconds = 0.0;             ///< all of it
};

/// The tolerance the gather volume settles to by default: a bounce changes the radiosity by less than 1e-4 of
/// the largest.
constexpr float kGatherDefaultTolerance = 1e-4f;

class Volume {
 public:
  /// Prepares the volume: fits the grid, voxelizes, finds the surface cells and their direct light (with
  /// surfaces sources or the gather), and builds the engine (the gather traces its ray tables). Throws
  /// SceneError for a scene without surfaces or light, UsageError when the grid does not fit the device.
  Volume(Scene scene, Device device, const VolumeSetup& setup);
  ~Volume();
  Volume(Volume&&) noexcept;
  Volume& operator=(Volume&&) noexcept;

  /// Changes engine, its options or the sources without voxelizing again (the grid and voxelizer stay; a
  /// different request throws UsageError); builds the engine the first time it is chosen and restarts the light.
  void reconfigure(const VolumeSetup& setup);
  /// Switches the diffusion's kernel, neighbours, preservation, storage or visibility between updates, keeping
  /// its light (Simulation::set_params); the setup records them. UsageError for a combination that cannot run.
  void set_diffusion_params(const SimulationParams& params);
  const VolumeSetup& setup() const;
  Engine engine() const;

  const Scene& scene() const;
  const GridSpec& grid() const;
  const std::vector<std::uint8_t>& solid() const;
  const DeviceInfo& device_info() const;
  /// The lights the volume's light comes from: the scene's punctual lights, then its emissive surfaces' pieces
  /// (direct_lights()); placements and grid.json index into it.
  const std::vector<Light>& lights() const;
  /// What preparing found worth telling the user (light placements, clamping, a dark scene), one line each.
  const std::vector<std::string>& notes() const;
  double voxelize_seconds() const;

  /// Moves the geometry to `posed`, the volume's scene in another pose (the same triangles, indices and
  /// materials; positions and punctual lights may differ: a glTF animation at another time, an object moved by
  /// hand). Incremental and exact: only the bricks that moved triangles cover, old and new, are voxelized again;
  /// only the surface cells near the changed cells are found again; the gather re-traces only the rays that can
  /// have changed (GatherVolume::update_geometry); the direct light is computed again. The grid, the surface cells
  /// and the ray tables then equal those of a fresh volume of `posed` on the same grid, bit for bit. The light
  /// carries on: the surface cells that stay keep their bounce light, the diffusion its field; run advance() or
  /// settle() for it to follow. UsageError for a scene whose triangles or materials differ.
  GeometryUpdate update_geometry(const Scene& posed);

  /// Replaces the punctual lights (the emissive surfaces' pieces stay) and restarts the light; with
  /// `keep_indirect` the surfaces keep their last bounce light (a light that moves keeps it while it moves).
  void set_lights(const std::vector<Light>& punctual, bool keep_indirect = false);
  /// Starts the light again from the sources.
  void restart();
  /// Runs until a step changes the light by less than `tolerance` (> 0), at most `max_steps` steps; with
  /// tolerance 0, exactly `max_steps`. Steps: the gather's bounces (relative change of the radiosity), the
  /// diffusion's updates (absolute change of a cell; with surfaces sources, run_bounces()).
  VolumeRun settle(float tolerance, int max_steps);
  /// A frame's work: `steps` gather bounces, or `steps` diffusion updates then, with surfaces sources, a gather
  /// from the volume when the bounce schedule says so (every frame with all bounces; with N bounces, N - 1 times,
  /// each after twice the grid's longest axis of updates).
  VolumeRun advance(int steps);

  /// The indirect irradiance at world points with unit normals, as compare and the renderer read it: the
  /// gather's field at p + n / 2 cells; the diffusion's normal-aware lookup (surfaces sources: at the reach
  /// points).
  std::vector<glm::vec3> irradiance(const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals) const;
  /// The same without the normal's help: the gather's field at the points themselves (E = c0 + c1 . n); the
  /// diffusion's plain trilinear lookup.
  std::vector<glm::vec3> plain_irradiance(const std::vector<glm::vec3>& points,
                                          const std::vector<glm::vec3>& normals) const;
  /// Three floats (RGB) per cell, x fastest: the diffusion's light, the gather field's c0 (the irradiance
  /// averaged over all directions).
  std::vector<float> mean_irradiance() const;
  /// What a renderer reads the volume with: the gather's field planes (3 planes, R, G, B, of 4 floats per cell,
  /// as the device holds them) or the diffusion's light; the lookup offset and reach it uses.
  float lookup_offset_cells() const;  ///< the gather: kGatherLookupOffset; the diffusion: 0.5
  float reach_cells() const;          ///< the diffusion with surfaces sources: the resolved reach; else 0

  /// The engines, for the renderer's uploads and white-box tests; null where the engine is not built.
  Simulation* diffusion();
  const Simulation* diffusion() const;
  GatherVolume* gather();
  const GatherVolume* gather() const;
  /// The surface cells and their direct light; null with the diffusion and lights sources until first needed.
  SurfaceSources* surfaces();
  const SurfaceSources* surfaces() const;
  /// Replaces the diffusion's simulation by what `adopt` makes of it (the viewer moves it to a device that shares
  /// its OpenGL context); the lights and sources are held in the new one again.
  void adopt_diffusion(const std::function<std::unique_ptr<Simulation>(std::unique_ptr<Simulation>)>& adopt);
  /// The gather bounces and diffusion gathers run since the lights were last set.
  int gathers() const;

  /// One line: scene, device, grid, the engine and what it ran, the time.
  std::string summary(const VolumeRun& run) const;
  /// grid.json (format "irvol-grid-1", docs/formats.md) for the volume after `run`, with `total_seconds` the
  /// whole run up to the writing.
  std::string grid_json(const VolumeRun& run, double total_seconds) const;
  /// Writes the grid files into the existing directory `dir` (docs/formats.md): light.npy (mean_irradiance()),
  /// solid.npy, visibility.npy and nearest.npy with the visibility extension, albedo.npy, direct.npy and
  /// normal.npy with surface cells, directional.npy with the gather, grid.json last. Each atomically.
  void write_grid_files(const std::string& dir, const VolumeRun& run, double total_seconds) const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace irvol
