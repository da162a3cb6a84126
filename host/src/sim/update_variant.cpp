#include "sim/update_variant.hpp"

#include <algorithm>
#include <sstream>

#include "irvol/error.hpp"

namespace irvol {

namespace {

/// Each core's slab must have at least this many cells: the split's extra commands cost ~20 us an update.
constexpr std::size_t kMinCellsPerSlab = 65536;
/// Prefetch distance in rows: within the 16-row work-group, so the core that prefetches is the one that reads.
constexpr int kPrefetchRows = 4;

/// The device's global memory cache, or 32 MiB (a server L3) where it reports none (PoCL).
std::uint64_t cache_bytes(const DeviceInfo& info) {
  return info.global_mem_cache_bytes > 0 ? info.global_mem_cache_bytes : (std::uint64_t{32} << 20);
}

std::string kernel_define(KernelKind kind) {
  switch (kind) {
    case KernelKind::Blur:
      return "-DKERNEL_BLUR";
    case KernelKind::Contribution:
      return "-DKERNEL_CONTRIBUTION";
    case KernelKind::Final:
      return "-DKERNEL_FINAL";
  }
  return {};
}

/// Runs of 4 cells where the compiler vectorizes explicit vector types (a preferred float vector width of 4 or
/// more: PoCL on a CPU), one cell per work-item where it vectorizes across work-items (width 1: GPUs, llvmpipe).
int cells_per_item_for(const DeviceInfo& info, const DeviceOptions& options) {
  return chosen_update_shape(info, options) == UpdateShape::Runs ? GridLayout::cells_per_run : 1;
}

/// x-contiguous rows, which PoCL vectorizes across work-items and GPUs coalesce. On a CPU one thread runs a
/// whole work-group: 16 rows of it keep the stencil's y neighbours in that core's cache. One cell per work-item:
/// 64 cells of a row side by side (two 32-wide GPU warps or llvmpipe's vectors), 4 rows.
glm::ivec3 work_group_for(int items, int cells_per_item, const DeviceInfo& info, const DeviceOptions& options) {
  if (options.work_group_x > 0) return {options.work_group_x, options.work_group_y, 1};
  if (cells_per_item == 1) return {std::min(64, (items + 7) / 8 * 8), 4, 1};
  if (info.is_gpu) return {32, 4, 1};
  return {std::min(64, (items + 7) / 8 * 8), 16, 1};
}

/// Per-core slabs (Device::Impl::core_queues): a core that keeps its planes re-reads its own writes from its
/// own cache, but PoCL often runs the cores' launches one after the other, so slabs trade parallel work for
/// locality. That pays only where an update is bound by moving light between caches (float storage, 6
/// neighbours, blur or contribution), while each core's share of the light fits in a cache, and with enough
/// cells per core. CoreSlabs::Force splits every update of two planes per core (tests).
std::vector<std::pair<int, int>> slabs_for(const SimulationParams& params, const GridLayout& layout,
                                           const Device::Impl& device) {
  const auto cores = static_cast<int>(device.core_queues.size());
  const glm::ivec3& dims = layout.dims();
  if (cores < 2 || dims.z < 2 * cores) return {};
  if (device.options.core_slabs != CoreSlabs::Force) {
    const bool cache_bound =
        params.storage == Storage::Float && params.neighbours == 6 && params.kernel != KernelKind::Final;
    if (!cache_bound) return {};
    if (layout.interior_cells() < static_cast<std::size_t>(cores) * kMinCellsPerSlab) return {};
    const std::uint64_t light = layout.buffer_bytes(StorageFormat::of(params.storage).light_bytes_per_cell);
    if (light > static_cast<std::uint64_t>(cores) * cache_bytes(device.info)) return {};
  }
  std::vector<std::pair<int, int>> planes;
  for (int s = 0; s < cores; ++s) {
    planes.emplace_back(static_cast<int>(std::int64_t{dims.z} * s / cores),
                        static_cast<int>(std::int64_t{dims.z} * (s + 1) / cores));
  }
  return planes;
}

/// Whether `device` can read `layout`'s light of `storage` through a 1D image over its buffer.
bool can_read_light_as_image(const GridLayout& layout, Storage storage, const Device::Impl& device) {
  return device.can_view_buffer_as_image(storage == Storage::Half ? CL_HALF_FLOAT : CL_FLOAT, layout.padded_cells());
}

/// Reads through images with one cell per work-item on llvmpipe, whose buffer loads at addresses that differ
/// between work-items are one scalar load per work-item and channel, while its texture fetches gather.
bool light_images_for(int cells_per_item, const GridLayout& layout, Storage storage, const Device::Impl& device) {
  if (cells_per_item != 1) return false;
  switch (device.options.light_reads) {
    case LightReads::Buffer:
      return false;
    case LightReads::Image:
      if (!can_read_light_as_image(layout, storage, device)) {
        throw UsageError("light reads through images: " + device.info.name + " cannot hold a " +
                         std::to_string(layout.padded_cells()) + "-texel RGBA " + to_string(storage) +
                         " image over a buffer");
      }
      return true;
    case LightReads::Auto:
      break;
  }
  return prefers_light_images(device.info, device.options) && can_read_light_as_image(layout, storage, device);
}

}  // namespace

UpdateVariant choose_update_variant(const SimulationParams& params, const GridLayout& layout,
                                    const Device::Impl& device) {
  const DeviceInfo& info = device.info;
  const StorageFormat format = StorageFormat::of(params.storage);
  UpdateVariant v;
  v.storage_options = GridLayout::device_defines();
  if (!format.device_defines().empty()) v.storage_options += " " + format.device_defines();

  v.cells_per_item = cells_per_item_for(info, device.options);
  std::string options = kernel_define(params.kernel) + " -DNEIGHBOURS=" + std::to_string(params.neighbours) +
                        " -DCELLS_PER_ITEM=" + std::to_string(v.cells_per_item);
  if (!format.device_defines().empty()) options += " " + format.device_defines();
  if (params.visibility) options += " -DVISIBILITY";
  v.light_images = light_images_for(v.cells_per_item, layout, params.storage, device);
  if (v.light_images) options += " -DLIGHT_IMAGE";
  // Software prefetch pays where the light does not fit in the cache, and only PoCL's clang compiles
  // __builtin_prefetch for a CPU.
  if (!info.is_gpu && info.is_pocl && v.cells_per_item == GridLayout::cells_per_run &&
      layout.buffer_bytes(format.light_bytes_per_cell) > cache_bytes(info)) {
    v.prefetch_rows = kPrefetchRows;
    options += " -DPREFETCH_ROWS=" + std::to_string(v.prefetch_rows);
  }
  // Light below 2^-126 (float denormals) is zero for every purpose, and computing with it is not free where
  // values underflow at the light's leading edge. Half storage is unaffected (its small values are normal
  // floats once converted).
  options += " -cl-denorms-are-zero";
  // PoCL compiles with clang, which knows _Float16 vectors: 16-wide half conversions (kernels/grid.clh). Not
  // for the final kernel: LLVM narrows its comparisons of converted halves to half comparisons, which x86
  // without AVX512-FP16 runs one element at a time.
  if (params.storage == Storage::Half && params.kernel != KernelKind::Final && info.is_pocl && !info.is_gpu) {
    v.clang_float16 = true;
    options += " -DCLANG_FLOAT16";
  }
  v.variant_options = options;
  v.diffuse_options = GridLayout::device_defines() + " " + options;

  const int items = (layout.dims().x + v.cells_per_item - 1) / v.cells_per_item;
  v.work_group = work_group_for(items, v.cells_per_item, info, device.options);
  v.slabs = slabs_for(params, layout, device);
  return v;
}

std::string UpdateVariant::description(const SimulationParams& params) const {
  std::ostringstream out;
  out << to_string(params.kernel) << "/" << params.neighbours << " " << to_string(params.storage);
  if (params.visibility) out << ", visibility";
  out << ", work-group " << work_group.x << "x" << work_group.y
      << (cells_per_item == 1 ? std::string(" (one cell per work-item)")
                              : " (runs of " + std::to_string(cells_per_item) + " cells)");
  out << ", "
      << (prefetch_rows > 0 ? "prefetch " + std::to_string(prefetch_rows) + " rows" : std::string("no prefetch"));
  if (clang_float16) out << ", clang _Float16 conversions";
  if (light_images) out << ", light read through images";
  out << ", " << (slabs.empty() ? std::string("whole-device updates") : std::to_string(slabs.size()) + " core slabs");
  out << "; options " << variant_options;
  return out.str();
}

}  // namespace irvol
