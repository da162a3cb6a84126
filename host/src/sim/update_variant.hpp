// The one place where an update's kernel variant and device policy are chosen: the -D options of
// kernels/diffuse.cl, the work-group, software prefetch, clang's _Float16 conversions and per-core slabs, from
// the parameters, the grid and the device's traits (and DeviceOptions, which can override or force them).
#pragma once
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <glm/vec3.hpp>

#include "cl/device_impl.hpp"
#include "irvol/layout.hpp"
#include "irvol/simulation.hpp"

namespace irvol {

struct UpdateVariant {
  /// The options that select this variant of kernels/diffuse.cl: kernel, neighbours, storage, visibility and
  /// the per-device choices below.
  std::string variant_options;
  /// All build options of kernels/diffuse.cl: the layout's constants and variant_options.
  std::string diffuse_options;
  /// Build options of kernels/reduce.cl and kernels/lookup.cl (layout and storage only).
  std::string storage_options;
  /// Cells of a row that one work-item of the diffusion kernel updates: GridLayout::cells_per_run (a run, 16-wide
  /// vectors) or 1.
  int cells_per_item = GridLayout::cells_per_run;
  /// The update kernels' work-group, x in work-items of cells_per_item cells.
  glm::ivec3 work_group{1};
  /// Rows ahead that the diffusion kernel prefetches the leading plane; 0 for none.
  int prefetch_rows = 0;
  /// diffuse reads the light through an image over the light buffer (-DLIGHT_IMAGE), with one cell per
  /// work-item: where the device's texture path gathers and its buffer loads do not (Mesa's llvmpipe).
  bool light_images = false;
  bool clang_float16 = false;
  /// The planes [first, end) of each core's slab of an update; empty where the whole device runs it.
  std::vector<std::pair<int, int>> slabs;

  /// One line: "final/26 float, work-group 64x16 (runs of 4 cells), prefetch 4 rows, 2 core slabs, ...".
  std::string description(const SimulationParams& params) const;
};

/// Chooses the variant of an update of `params` on `layout`'s grid on `device`.
UpdateVariant choose_update_variant(const SimulationParams& params, const GridLayout& layout,
                                    const Device::Impl& device);

}  // namespace irvol
