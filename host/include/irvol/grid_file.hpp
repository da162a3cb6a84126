// The grid files: a simulated volume as NumPy arrays plus grid.json, everything an independent reader needs
// to interpret them (what `irvol simulate --out DIR` writes; docs/formats.md describes the fields).
#pragma once
#include <filesystem>
#include <string>
#include <vector>

#include "irvol/scene.hpp"
#include "irvol/directional.hpp"
#include "irvol/simulation.hpp"
#include "irvol/surface_sources.hpp"

namespace irvol {

/// How a volume was made and run: what grid.json records beyond what the Simulation knows itself.
struct GridRun {
  std::string voxelizer = "device";  ///< "device" (voxelize_on_device) or "cpu" (voxelize_reference)
  bool fill_interior = false;        ///< fill_interior() was applied to the solid mask
  ConvergenceReport convergence;     ///< the updates run; with a tolerance, whether and at what change it converged
  float tolerance = 0.0f;            ///< > 0: run_until_converged(tolerance, max_updates); otherwise a fixed count
  int max_updates = 0;               ///< with a tolerance: the most updates allowed
  double total_seconds = 0.0;        ///< the whole run up to the writing of the files
  double voxelize_seconds = 0.0;
  double simulate_seconds = 0.0;  ///< the updates, device queue drained
  double cell_updates_per_second = 0.0;
  /// The lights the volume's sources came from, in the simulation's order (the scene's punctual lights, then its
  /// emitter pieces: direct_lights()); empty: the scene's lights.
  std::vector<Light> lights;
  SourceModel sources = SourceModel::Lights;
  int bounces = 0;           ///< with surfaces: --bounces (0: all, by continuous feedback)
  int gathers = 0;           ///< with surfaces: the feedbacks from the volume to the surface cells run
  float reach_cells = 0.0f;  ///< with surfaces: the lookup's reach (BounceOptions::reach_cells, resolved)
  int rebalances = 0;        ///< with surfaces: power balances run (BounceReport::rebalances)
  bool balanced = false;     ///< with surfaces: the last balance changed it by less than its tolerance
  /// With surfaces: its cells, written as albedo.npy, direct.npy and normal.npy.
  const SurfaceSources* surfaces = nullptr;
  /// With --kernel directional: the directional volume, written as directional.npy (and its c0 as light.npy).
  const DirectionalVolume* directional = nullptr;
};

/// The text of grid.json (format "irvol-grid-1": JSON indented by two spaces, ending in a newline) for
/// `simulation`, whose grid was made from `scene` (the scene its lights came from, in the same order): the
/// scene's name and triangle count; dims, gridToWorld (four rows of four) and cellSize; solidCells; the run's
/// voxelizer, fillInterior, kernel parameters, updates and (with a tolerance) convergence; each light's
/// placement (index, name, position, color, injected, cell or null, note when it has one); the device; the
/// timings. Throws UsageError when `scene` has fewer lights than the simulation places.
std::string grid_json(const Scene& scene, const Simulation& simulation, const GridRun& run);

/// Writes the grid files into the existing directory `dir`, in this order: light.npy (float32, shape
/// (nz, ny, nx, 3): `light`, as simulation.download_light() returned it), solid.npy (uint8, (nz, ny, nx): the
/// simulation's solid mask), with the visibility extension on visibility.npy (float32, V per cell) and
/// nearest.npy (int32, the nearest light's index or -1) downloaded from the simulation, with surface sources
/// albedo.npy, direct.npy and normal.npy (float32, (nz, ny, nx, 3): per surface cell its albedo, direct
/// irradiance and outward normal, 0 elsewhere), with a directional volume directional.npy (float32, (nz, ny, nx,
/// 3, 4): per cell and channel (c0, c1x, c1y, c1z), directional_basis_description()), and last grid.json
/// (grid_json). Each file is written atomically (write_file_atomic): throws IoError naming the file that
/// cannot be written, DeviceError when a download fails, UsageError when `light` has the wrong size.
void write_grid_files(const std::filesystem::path& dir, const Scene& scene, const Simulation& simulation,
                      const std::vector<float>& light, const GridRun& run);

}  // namespace irvol
