// The dynamic irradiance volume on an OpenCL device (docs/method.md sections 2 to 4).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include "irvol/device.hpp"
#include "irvol/gl_sharing.hpp"
#include "irvol/grid.hpp"
#include "irvol/layout.hpp"
#include "irvol/scene.hpp"

namespace irvol {

/// Which kernel of docs/method.md section 3 an update runs.
enum class KernelKind { Blur, Contribution, Final };

/// "blur", "contribution", "final".
std::string to_string(KernelKind kind);

/// Parameters of an update. `preservation` is f in (0, 1]; the blur kernel does not use it (docs/method.md section 3,
/// step 1).
struct SimulationParams {
  KernelKind kernel = KernelKind::Final;
  int neighbours = 26;          ///< 6, 18 or 26
  float preservation = 0.999f;  ///< 1 means none
  Storage storage = Storage::Float;
  /// The cell visibility extension (docs/method.md section 5): light is scaled by V where V < threshold.
  bool visibility = false;
  float visibility_threshold = 0.5f;  ///< in [0, 1]; 0 leaves the light unchanged, 1 scales all hidden light

  /// Throws UsageError naming the bad value.
  void validate() const;
};

/// Where one light ended up (docs/method.md section 2).
struct LightPlacement {
  int light = -1;            ///< index into the light list given
  glm::vec3 position{0.0f};  ///< world position
  glm::vec3 color{0.0f};
  glm::ivec3 cell{-1};  ///< cell actually injected; (-1,-1,-1) when nothing is injected
  bool injected = false;
  std::string note;  ///< why it moved or injects nothing, and what holding it loses (spot, emitter); else empty
};

/// Places lights: the cell containing the position; a solid cell moves to the non-solid one of its 26
/// neighbours whose centre is nearest (ties: lowest cell index); outside the grid, non-finite, or no such
/// neighbour: nothing injected, with a note. Spot and emitter lights are held like point lights (a note says their
/// cone or lobe is lost); directional lights, having no position, inject nothing (with a note).
std::vector<LightPlacement> place_lights(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                         const std::vector<Light>& lights);

/// Held-source values per cell: each injected cell once, with the summed colour of its lights; sorted by cell.
struct Injection {
  std::vector<std::int32_t> cells;  ///< linear cell indices
  std::vector<glm::vec3> colors;
  std::vector<std::int32_t> lights;  ///< the lowest index of the lights in each cell (its nearest light)
};
Injection injection_from(const GridSpec& grid, const std::vector<LightPlacement>& placements);

/// Q of docs/method.md section 5 per light: (i, j, k, 1) for the cell it injects into, (0, 0, 0, 0) when it injects
/// nothing and takes no part.
std::vector<glm::ivec4> light_cells(const std::vector<LightPlacement>& placements);

/// Result of run_until_converged().
struct ConvergenceReport {
  int updates = 0;           ///< updates run by this call
  float last_change = 0.0f;  ///< max |B - A| of the last update
  bool converged = false;    ///< last_change < tolerance
};

/// Options of the irradiance lookup (docs/method.md section 6).
struct LookupOptions {
  bool normal_aware = false;  ///< offset along the normal and leave solid/unlit samples out
  float normal_offset_cells = 0.5f;
};

/// Owns the device memory of one volume: two light buffers (double-buffered) and the per-cell flags. The grid
/// stays resident; changing lights only uploads a small injection list.
class Simulation {
 public:
  /// Throws UsageError, saying how much memory is needed and how much the device has, when a simulation of
  /// `grid` with `params` cannot fit (CL_DEVICE_MAX_MEM_ALLOC_SIZE and CL_DEVICE_GLOBAL_MEM_SIZE).
  static void check_fits(const Device& device, const GridSpec& grid, const SimulationParams& params);

  /// Uploads the grid. Checks the memory it needs against the device before allocating (UsageError).
  Simulation(Device device, const GridSpec& grid, std::vector<std::uint8_t> solid, const SimulationParams& params);
  ~Simulation();
  Simulation(Simulation&&) noexcept;
  Simulation& operator=(Simulation&&) noexcept;

  /// Switches kernel, neighbourhood, preservation or storage between updates; the light is kept (converted
  /// when the storage changes).
  void set_params(const SimulationParams& params);
  const SimulationParams& params() const;

  /// Replaces the solid mask (a moved object) and carries on: the light of cells that stay open is kept, cells
  /// that turn solid lose theirs, cells that open start dark. The lights or held cells must be set again after it
  /// (their placements depend on the mask). UsageError for a mask of another size.
  void set_solid(std::vector<std::uint8_t> solid);
  /// Replaces the lights; takes effect at the next update's injection. Does not touch the grid.
  void set_lights(const std::vector<Light>& lights);
  const std::vector<LightPlacement>& light_placements() const;
  /// Replaces the held sources by `held` (cells ascending, as injection_from gives them; lights may be -1): the
  /// surfaces model holds open cells at the reflected light (irvol/surface_sources.hpp). Clears the light
  /// placements. Takes effect at the next update's injection; UsageError on a cell outside the grid, out of order,
  /// or a colour that is negative or not finite.
  void set_held_cells(const Injection& held);

  /// Zeroes both buffers and injects the current lights into the read buffer (docs/method.md section 2, "Start").
  void reset();
  /// Runs `updates` updates (kernel pass + injection each).
  void step(int updates = 1);
  /// Runs one update and returns max |B - A| over all cells and channels.
  float step_measuring_change();
  /// Runs updates until the change of one update falls below `tolerance`, at most `max_updates`.
  ConvergenceReport run_until_converged(float tolerance, int max_updates);
  /// Blocks until every queued update has finished.
  void finish();

  /// Replaces the current light (three floats per cell, finite and not negative: UsageError otherwise), e.g.
  /// to restore a saved volume or to test lookups.
  void set_light(const std::vector<float>& rgb);
  /// Light after the last update, three floats (RGB) per cell, x-fastest.
  std::vector<float> download_light() const;
  /// With the visibility extension: V per cell, and the nearest light's index per cell (-1 for none).
  /// Throws UsageError when the extension is off.
  std::vector<float> download_visibility() const;
  std::vector<std::int32_t> download_nearest() const;
  /// CL/GL interop (docs/interop.md): writes the light of download_light() into `target`, a buffer of the OpenGL
  /// context this simulation's device shares (open_device_shared_with_gl), as `texels` per cell, unpadded, x
  /// fastest, alpha 1: what glTexSubImage3D(GL_TEXTURE_3D, ..., GL_RGBA, GL_HALF_FLOAT or GL_FLOAT) reads from a
  /// bound pixel-unpack buffer. Acquires the buffer, runs the copy kernel, releases it and waits for all three:
  /// OpenGL must have finished with the buffer before the call (glFinish) and may use it when the call returns.
  /// UsageError when `target` belongs to another context or holds fewer bytes than the grid needs.
  void copy_light_to(SharedGlBuffer& target, LightTexels texels) const;
  /// Irradiance at world points (normals may be empty unless normal_aware), computed on the device.
  std::vector<glm::vec3> lookup(const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                const LookupOptions& options) const;

  /// While on, the kernels of each update are timed by OpenCL profiling events.
  void set_profiling(bool on);
  /// Device seconds of the kernels run since profiling was switched on or last read (waits for them).
  double profiled_seconds();

  int updates_run() const;
  /// How many launches, one per CPU core, an update is split into (planes in z, the same for each core every
  /// update); 1 where the whole device runs an update as one launch.
  int update_slabs() const;
  /// The kernel variant and device policy this simulation runs, in words: kernel, neighbours, storage, the
  /// work-group, the kernels' -D options and the per-device choices (prefetch, slabs, half conversions).
  std::string variant_description() const;
  const GridSpec& grid() const;
  const std::vector<std::uint8_t>& solid() const;
  const DeviceInfo& device_info() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace irvol
