#include "irvol/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <utility>

#include "cl/device_impl.hpp"
#include "cl/gl_sharing_impl.hpp"
#include "cl/launch.hpp"
#include "cl/typed_kernel.hpp"
#include "irvol/error.hpp"
#include "sim/update_variant.hpp"

namespace irvol {

std::string to_string(KernelKind kind) {
  switch (kind) {
    case KernelKind::Blur:
      return "blur";
    case KernelKind::Contribution:
      return "contribution";
    case KernelKind::Final:
      return "final";
  }
  return "unknown";
}

void SimulationParams::validate() const {
  if (neighbours != 6 && neighbours != 18 && neighbours != 26) {
    throw UsageError("neighbours " + std::to_string(neighbours) + ": expected 6, 18 or 26");
  }
  if (!(preservation > 0.0f && preservation <= 1.0f)) {
    throw UsageError("preservation " + std::to_string(preservation) + ": expected a value in (0, 1]");
  }
  if (!(visibility_threshold >= 0.0f && visibility_threshold <= 1.0f)) {
    throw UsageError("visibility threshold " + std::to_string(visibility_threshold) + ": expected a value in [0, 1]");
  }
}

namespace {

constexpr std::size_t kReduceGroup = 64;
constexpr std::size_t kReduceCellsPerItem = 1024;
/// Work-groups of the injection kernels: left to itself PoCL may run thousands of one-item groups.
constexpr std::size_t kInjectGroup = 64;

// The kernels' argument lists, in the order of their parameters in kernels/diffuse.cl, reduce.cl, lookup.cl.
// diffuse's first argument, the light it reads, is the buffer or, with UpdateVariant::light_images, an image
// over it.
using DiffuseKernel =
    TypedKernel<cl::Memory, cl::Buffer, cl::Buffer, cl_int, cl_int, cl_int, cl_int, cl_long, cl_int, cl_float>;
using DiffuseVisibilityKernel = TypedKernel<cl::Memory, cl::Buffer, cl::Buffer, cl_int, cl_int, cl_int, cl_int, cl_long,
                                            cl_int, cl_float, cl::Buffer, cl_float>;
using UpdateVisibilityKernel = TypedKernel<cl::Buffer, cl_int, cl_int, cl_int, cl_int, cl_long, cl_int, cl::Buffer,
                                           cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer, cl_int>;
using InjectKernel = TypedKernel<cl::Buffer, cl::Buffer, cl::Buffer, cl_int, cl_int>;
using InjectVisibilityKernel = TypedKernel<cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer, cl_int, cl_int>;
using ClearLightKernel = TypedKernel<cl::Buffer, cl_ulong>;
using InitVisibilityKernel = TypedKernel<cl::Buffer, cl::Buffer, cl::Buffer, cl_ulong>;
using ReduceKernel = TypedKernel<cl::Buffer, cl::Buffer, cl_ulong, cl::Buffer, cl::LocalSpaceArg>;
using LookupKernel = TypedKernel<cl::Buffer, cl::Buffer, cl_int, cl_int, cl_int, cl_int, cl_long, cl::Buffer,
                                 cl::Buffer, cl_float, cl_int, cl::Buffer>;

/// Bytes of the buffers a simulation of `dims` with `params` holds: the largest one and all together.
struct MemoryNeeds {
  double light = 0.0;  ///< one light buffer, the largest
  double total = 0.0;
};
MemoryNeeds memory_needs(const glm::ivec3& dims, const SimulationParams& params) {
  const StorageFormat format = StorageFormat::of(params.storage);
  MemoryNeeds needs;
  needs.light = GridLayout::buffer_bytes(dims, static_cast<double>(format.light_bytes_per_cell));
  const double visibility =
      params.visibility
          ? GridLayout::buffer_bytes(dims, static_cast<double>(format.visibility_bytes_per_cell + sizeof(cl_int)))
          : 0.0;
  needs.total = 2.0 * (needs.light + visibility) + GridLayout::buffer_bytes(dims, 1.0);
  return needs;
}

}  // namespace

struct Simulation::State {
  explicit State(Device d) : device(std::move(d)) {}
  // Commands may still be queued when an error unwinds the simulation: let them finish before the buffers
  // they use are released (PoCL crashes at exit otherwise).
  ~State() {
    try {
      device.impl().queue.finish();
      for (cl::CommandQueue& core : device.impl().core_queues) core.finish();
    } catch (const cl::Error&) {
    }
  }
  State(const State&) = delete;
  State& operator=(const State&) = delete;
  Device device;
  GridSpec grid;
  GridLayout layout;
  std::vector<std::uint8_t> solid;
  SimulationParams params;
  StorageFormat format;
  UpdateVariant variant;
  std::vector<LightPlacement> placements;
  Injection injection;

  cl::Buffer a, b;  // a: last written (read by the next update); b: written by the next update
  // With variant.light_images, the images over the light buffers diffuse has read through, by buffer. An image
  // keeps its buffer alive, so a cached handle is never that of a freed and reallocated buffer.
  std::vector<std::pair<cl::Buffer, cl::Image1DBuffer>> light_images;
  // The visibility extension's V and nearest light, double-buffered with the light (only with visibility).
  cl::Buffer vis_a, vis_b, near_a, near_b;
  DeviceBuffer<std::uint8_t> flags;
  DeviceBuffer<cl_long> inject_cells;  // padded indices
  DeviceBuffer<cl_float4> inject_colors;
  DeviceBuffer<std::int32_t> inject_lights;
  DeviceBuffer<cl_int4> light_cell_table;  // Q per light; read only at the indices cells hold
  std::size_t light_count = 0;
  DeviceBuffer<cl_uint> change;
  DiffuseKernel diffuse;
  DiffuseVisibilityKernel diffuse_visibility;
  UpdateVisibilityKernel update_visibility;
  InjectKernel inject;
  InjectVisibilityKernel inject_visibility;
  ClearLightKernel clear_light;
  InitVisibilityKernel init_visibility;
  ReduceKernel reduce;
  bool profiling = false;
  /// While profiling, the events of the update's launches, grouped: the launches of one group ran side by
  /// side (an update's slabs), so a group counts from its first start to its last end.
  std::vector<std::vector<cl::Event>> events;
  int updates = 0;

  Device::Impl& dev() const { return device.impl(); }
  cl::CommandQueue& queue() const { return dev().queue; }
  std::size_t cells() const { return layout.interior_cells(); }
  std::size_t padded_cells() const { return layout.padded_cells(); }
  std::size_t light_bytes() const { return layout.buffer_bytes(format.light_bytes_per_cell); }
  std::size_t vis_bytes() const { return layout.buffer_bytes(format.visibility_bytes_per_cell); }
  std::size_t nearest_bytes() const { return layout.buffer_bytes(sizeof(cl_int)); }

  /// Launches a kernel on the device's queue, keeping its event while profiling.
  void launch(const cl::Kernel& kernel, const cl::NDRange& global, const cl::NDRange& local = cl::NullRange) {
    cl::Event event;
    dev().enqueue(kernel, global, local, profiling ? &event : nullptr);
    if (profiling) events.push_back({event});
  }

  /// Chooses the variant for the current parameters and builds its kernels.
  void build_kernels() {
    format = StorageFormat::of(params.storage);
    variant = choose_update_variant(params, layout, dev());
    cl::Program program = dev().program("diffuse.cl", variant.diffuse_options);
    diffuse = params.visibility ? DiffuseKernel() : DiffuseKernel(program, "diffuse");
    diffuse_visibility = params.visibility ? DiffuseVisibilityKernel(program, "diffuse") : DiffuseVisibilityKernel();
    inject = InjectKernel(program, "inject");
    clear_light = ClearLightKernel(program, "clear_light");
    init_visibility = params.visibility ? InitVisibilityKernel(program, "init_visibility") : InitVisibilityKernel();
    inject_visibility =
        params.visibility ? InjectVisibilityKernel(program, "inject_visibility") : InjectVisibilityKernel();
    update_visibility =
        params.visibility ? UpdateVisibilityKernel(program, "update_visibility") : UpdateVisibilityKernel();
    reduce = ReduceKernel(dev().program("reduce.cl", variant.storage_options), "max_abs_diff");
  }

  void upload_flags() { flags.write(queue(), layout.padded_flags(solid, params.neighbours)); }

  void upload_injection() {
    const std::vector<glm::ivec4> cells_of_lights = light_cells(placements);
    light_count = cells_of_lights.size();
    if (light_cell_table.size() < cells_of_lights.size()) {
      light_cell_table = DeviceBuffer<cl_int4>(dev(), cells_of_lights.size(), CL_MEM_READ_ONLY);
    }
    std::vector<cl_int4> table(cells_of_lights.size());
    for (std::size_t l = 0; l < table.size(); ++l) {
      table[l] = {{cells_of_lights[l].x, cells_of_lights[l].y, cells_of_lights[l].z, cells_of_lights[l].w}};
    }
    light_cell_table.write(queue(), table);
    if (injection.cells.empty()) return;
    if (inject_cells.size() < injection.cells.size()) {
      inject_cells = DeviceBuffer<cl_long>(dev(), injection.cells.size(), CL_MEM_READ_ONLY);
      inject_colors = DeviceBuffer<cl_float4>(dev(), injection.cells.size(), CL_MEM_READ_ONLY);
      inject_lights = DeviceBuffer<std::int32_t>(dev(), injection.cells.size(), CL_MEM_READ_ONLY);
    }
    std::vector<cl_float4> colors(injection.colors.size());
    for (std::size_t n = 0; n < colors.size(); ++n) {
      colors[n] = {{injection.colors[n].x, injection.colors[n].y, injection.colors[n].z, 0.0f}};
    }
    std::vector<cl_long> padded_cells_of_injection(injection.cells.size());
    for (std::size_t n = 0; n < injection.cells.size(); ++n) {
      padded_cells_of_injection[n] =
          static_cast<cl_long>(layout.padded_index(static_cast<std::size_t>(injection.cells[n])));
    }
    inject_cells.write(queue(), padded_cells_of_injection);
    inject_colors.write(queue(), colors);
    inject_lights.write(queue(), injection.lights);
  }

  /// Injects the lights into `target`; with visibility also their cells' nearest light and V (not at the
  /// start, where nearest lights begin as none: pass null buffers).
  void enqueue_inject(cl::Buffer& target, cl::Buffer* visibility, cl::Buffer* nearest) {
    if (injection.cells.empty()) return;
    enqueue_inject_cells(nullptr, 0, injection.cells.size(), target, visibility, nearest, nullptr);
  }

  /// Injects the cells [first, end) of the injection on `core` (one of the core queues; its events go to
  /// `core_events`), or with `core` null on the device's queue (launch() keeps the events).
  void enqueue_inject_cells(cl::CommandQueue* core, std::size_t first, std::size_t end, cl::Buffer& target,
                            cl::Buffer* visibility, cl::Buffer* nearest, std::vector<cl::Event>* core_events) {
    const cl::NDRange range(round_up(end - first, kInjectGroup));
    const auto first_cell = static_cast<cl_int>(first);
    const auto count = static_cast<cl_int>(end);  // the kernels skip work-items from `end` on
    const auto run = [&](const cl::Kernel& kernel) {
      if (core == nullptr) {
        launch(kernel, range, cl::NDRange(kInjectGroup));
        return;
      }
      cl::Event event;
      dev().enqueue_on(*core, kernel, range, cl::NDRange(kInjectGroup), nullptr, &event);
      core_events->push_back(event);
    };
    inject.bind(target, inject_cells.get(), inject_colors.get(), first_cell, count);
    run(inject.get());
    if (params.visibility && visibility != nullptr) {
      inject_visibility.bind(*visibility, *nearest, inject_cells.get(), inject_lights.get(), first_cell, count);
      run(inject_visibility.get());
    }
  }

  /// The range of injection cells in the planes [z0, z1): injection_from() lists cells in ascending index
  /// order, and a cell's linear index grows with its plane.
  std::pair<std::size_t, std::size_t> injection_cells_in(int z0, int z1) const {
    const std::int64_t plane = std::int64_t{grid.dims.x} * grid.dims.y;
    const auto& cells_of = injection.cells;
    const auto first = std::lower_bound(cells_of.begin(), cells_of.end(), plane * z0,
                                        [](std::int32_t cell, std::int64_t bound) { return cell < bound; });
    const auto end = std::lower_bound(first, cells_of.end(), plane * z1,
                                      [](std::int32_t cell, std::int64_t bound) { return cell < bound; });
    return {static_cast<std::size_t>(first - cells_of.begin()), static_cast<std::size_t>(end - cells_of.begin())};
  }

  /// What diffuse reads the light of `buffer` through: the buffer itself or, with variant.light_images, an
  /// image of the storage format's four channels over it, made once per buffer (and dropped with it).
  cl::Memory light_source(const cl::Buffer& buffer) {
    if (!variant.light_images) return buffer;
    light_images.erase(std::remove_if(light_images.begin(), light_images.end(),
                                      [&](const auto& entry) { return entry.first() != a() && entry.first() != b(); }),
                       light_images.end());
    for (const auto& [light, image] : light_images) {
      if (light() == buffer()) return image;
    }
    const cl::ImageFormat channels(CL_RGBA, params.storage == Storage::Half ? CL_HALF_FLOAT : CL_FLOAT);
    light_images.emplace_back(buffer,
                              cl::Image1DBuffer(dev().context, CL_MEM_READ_ONLY, channels, padded_cells(), buffer));
    return light_images.back().second;
  }

  /// Binds the update kernels' arguments for the launch that starts at plane `first_plane`.
  void bind_update(cl_int first_plane) {
    const auto nx = static_cast<cl_int>(grid.dims.x);
    const auto ny = static_cast<cl_int>(grid.dims.y);
    const auto nz = static_cast<cl_int>(grid.dims.z);
    const auto pitch = static_cast<cl_int>(layout.pitch());
    const auto plane = static_cast<cl_long>(layout.plane());
    const auto lights = static_cast<cl_int>(light_count);
    if (update_visibility) {
      update_visibility.bind(flags.get(), nx, ny, nz, pitch, plane, first_plane, vis_a, vis_b, near_a, near_b,
                             light_cell_table.get(), lights);
    }
    const cl::Memory source = light_source(a);
    if (params.visibility) {
      diffuse_visibility.bind(source, b, flags.get(), nx, ny, nz, pitch, plane, first_plane, params.preservation, vis_b,
                              params.visibility_threshold);
    } else {
      diffuse.bind(source, b, flags.get(), nx, ny, nz, pitch, plane, first_plane, params.preservation);
    }
  }
  const cl::Kernel& diffuse_kernel() const { return params.visibility ? diffuse_visibility.get() : diffuse.get(); }

  void enqueue_update() {
    // diffuse updates variant.cells_per_item cells along x per work-item; update_visibility one cell.
    const int runs = (grid.dims.x + variant.cells_per_item - 1) / variant.cells_per_item;
    const glm::ivec3& group = variant.work_group;
    const auto gx = static_cast<std::size_t>(group.x);
    const auto gy = static_cast<std::size_t>(group.y);
    const cl::NDRange run_range(round_up(static_cast<std::size_t>(runs), gx),
                                round_up(static_cast<std::size_t>(grid.dims.y), gy),
                                static_cast<std::size_t>(grid.dims.z));
    const cl::NDRange range(round_up(static_cast<std::size_t>(grid.dims.x), gx),
                            round_up(static_cast<std::size_t>(grid.dims.y), gy), static_cast<std::size_t>(grid.dims.z));
    const cl::NDRange local(gx, gy, 1);
    if (!variant.slabs.empty()) {
      const std::vector<cl::Event> slabs_done = enqueue_slabs(run_range, range, local);
      queue().enqueueBarrierWithWaitList(&slabs_done);
      return;
    }
    bind_update(0);
    if (update_visibility) launch(update_visibility.get(), range, local);
    launch(diffuse_kernel(), run_range, local);
    enqueue_inject(b, &vis_b, &near_b);
  }

  /// The update as one launch per core, each core the same planes every update (core_sub_devices in
  /// host/src/cl/device.cpp says why) and then the injection into those planes, after everything queued
  /// before on the device's queue; returns each core's last event, which the next command on that queue must
  /// wait for. Every cell is computed as in one launch, so the results are the same.
  std::vector<cl::Event> enqueue_slabs(const cl::NDRange& run_range, const cl::NDRange& range,
                                       const cl::NDRange& local) {
    cl::Event ready;
    queue().enqueueMarkerWithWaitList(nullptr, &ready);
    const std::vector<cl::Event> after_ready{ready};
    std::vector<cl::Event> done;
    std::vector<cl::Event> profiled;
    for (std::size_t s = 0; s < variant.slabs.size(); ++s) {
      const auto [z0, z1] = variant.slabs[s];
      cl::CommandQueue& core = dev().core_queues[s];
      const auto depth = static_cast<std::size_t>(z1 - z0);
      const std::vector<cl::Event>* wait = &after_ready;
      bind_update(static_cast<cl_int>(z0));
      if (update_visibility) {
        cl::Event event;
        dev().enqueue_on(core, update_visibility.get(), cl::NDRange(range[0], range[1], depth), local, wait, &event);
        profiled.push_back(event);
        wait = nullptr;  // the core's queue is in order: diffuse follows update_visibility
      }
      cl::Event event;
      dev().enqueue_on(core, diffuse_kernel(), cl::NDRange(run_range[0], run_range[1], depth), local, wait, &event);
      profiled.push_back(event);
      // The core injects the lights of its own planes, cells it has just written and holds in its cache; the
      // device's queue then has one command less per update.
      const auto [first, end] = injection_cells_in(z0, z1);
      std::vector<cl::Event> injected;
      if (end > first) enqueue_inject_cells(&core, first, end, b, &vis_b, &near_b, &injected);
      profiled.insert(profiled.end(), injected.begin(), injected.end());
      done.push_back(injected.empty() ? event : injected.back());
      core.flush();
    }
    if (profiling) events.push_back(profiled);
    return done;
  }

  float measure_change() {
    const cl_uint zero = 0;
    queue().enqueueWriteBuffer(change.get(), CL_FALSE, 0, sizeof(zero), &zero);
    // Up to 1024 groups, more where a work-item would otherwise reduce over kReduceCellsPerItem cells: llvmpipe
    // ends a work-item's loops after 65535 iterations (docs/devices.md).
    const std::size_t cells = padded_cells();
    const std::size_t most_groups = std::max<std::size_t>(
        1024, (cells + kReduceGroup * kReduceCellsPerItem - 1) / (kReduceGroup * kReduceCellsPerItem));
    const std::size_t groups = std::clamp<std::size_t>((cells + kReduceGroup - 1) / kReduceGroup, 1, most_groups);
    reduce.bind(a, b, static_cast<cl_ulong>(padded_cells()), change.get(), cl::Local(kReduceGroup * sizeof(float)));
    dev().enqueue(reduce.get(), cl::NDRange(groups * kReduceGroup), cl::NDRange(kReduceGroup));
    cl_uint bits = 0;
    queue().enqueueReadBuffer(change.get(), CL_TRUE, 0, sizeof(bits), &bits);
    float value = 0.0f;
    std::memcpy(&value, &bits, sizeof(value));
    return value;
  }

  void swap_buffers() {
    std::swap(a, b);
    std::swap(vis_a, vis_b);
    std::swap(near_a, near_b);
  }

  void allocate_light() {
    Simulation::check_fits(device, grid, params);
    const StorageFormat new_format = StorageFormat::of(params.storage);
    a = dev().create_buffer(CL_MEM_READ_WRITE, layout.buffer_bytes(new_format.light_bytes_per_cell));
    b = dev().create_buffer(CL_MEM_READ_WRITE, layout.buffer_bytes(new_format.light_bytes_per_cell));
    if (params.visibility) {
      vis_a = dev().create_buffer(CL_MEM_READ_WRITE, layout.buffer_bytes(new_format.visibility_bytes_per_cell));
      vis_b = dev().create_buffer(CL_MEM_READ_WRITE, layout.buffer_bytes(new_format.visibility_bytes_per_cell));
      near_a = dev().create_buffer(CL_MEM_READ_WRITE, nearest_bytes());
      near_b = dev().create_buffer(CL_MEM_READ_WRITE, nearest_bytes());
    } else {
      vis_a = vis_b = near_a = near_b = cl::Buffer();
    }
  }

  void reset_visibility() {
    if (!params.visibility) return;
    for (cl::Buffer* vis : {&vis_a, &vis_b}) {
      cl::Buffer& nearest = vis == &vis_a ? near_a : near_b;
      init_visibility.bind(flags.get(), *vis, nearest, static_cast<cl_ulong>(padded_cells()));
      dev().enqueue(init_visibility.get(), cl::NDRange(padded_cells()), cl::NullRange);
    }
  }

  /// Zero light in both buffers, the halo included.
  void clear_buffers() {
    for (cl::Buffer* buffer : {&a, &b}) {
      clear_light.bind(*buffer, static_cast<cl_ulong>(padded_cells()));
      dev().enqueue(clear_light.get(), cl::NDRange(padded_cells()), cl::NullRange);
    }
  }

  void reset() {
    clear_buffers();
    reset_visibility();
    enqueue_inject(a, nullptr, nullptr);
    queue().finish();
    updates = 0;
  }

  /// The stored bytes of a whole buffer.
  std::vector<unsigned char> read_raw(const cl::Buffer& buffer, std::size_t bytes) const {
    std::vector<unsigned char> raw(bytes);
    queue().enqueueReadBuffer(buffer, CL_TRUE, 0, bytes, raw.data());
    return raw;
  }

  std::vector<float> download_visibility() const {
    const std::vector<unsigned char> raw = read_raw(vis_a, vis_bytes());
    std::vector<float> v(cells());
    for (std::size_t c = 0; c < cells(); ++c) {
      v[c] = format.decode_visibility(raw.data() + layout.padded_index(c) * format.visibility_bytes_per_cell);
    }
    return v;
  }

  std::vector<std::int32_t> download_nearest() const {
    std::vector<std::int32_t> raw(padded_cells());
    queue().enqueueReadBuffer(near_a, CL_TRUE, 0, nearest_bytes(), raw.data());
    return layout.unpad(raw);
  }

  /// Replaces the interior's V and nearest lights; the halo keeps V = 1 and no nearest light.
  void upload_visibility(const std::vector<float>& v, const std::vector<std::int32_t>& n) {
    std::vector<unsigned char> raw(vis_bytes());
    for (std::size_t c = 0; c < padded_cells(); ++c)
      format.encode_visibility(1.0f, raw.data() + c * format.visibility_bytes_per_cell);
    for (std::size_t c = 0; c < cells(); ++c) {
      format.encode_visibility(v[c], raw.data() + layout.padded_index(c) * format.visibility_bytes_per_cell);
    }
    queue().enqueueWriteBuffer(vis_a, CL_TRUE, 0, raw.size(), raw.data());
    const std::vector<std::int32_t> nearest = layout.pad(n, std::int32_t{-1});
    queue().enqueueWriteBuffer(near_a, CL_TRUE, 0, nearest_bytes(), nearest.data());
  }

  /// Light as float RGB triples (solid cells hold their light negated: decode_light gives |value|).
  std::vector<float> download() const {
    const std::vector<unsigned char> raw = read_raw(a, light_bytes());
    std::vector<float> rgb(cells() * 3);
    for (std::size_t c = 0; c < cells(); ++c) {
      const glm::vec3 v = format.decode_light(raw.data() + layout.padded_index(c) * format.light_bytes_per_cell);
      for (int ch = 0; ch < 3; ++ch) rgb[c * 3 + ch] = v[ch];
    }
    return rgb;
  }

  /// Replaces the light of the interior; solid cells store theirs negated, the halo stays zero.
  void upload(const std::vector<float>& rgb) {
    std::vector<unsigned char> raw(light_bytes(), 0);
    for (std::size_t c = 0; c < cells(); ++c) {
      format.encode_light(&rgb[c * 3], solid[c] ? -1.0f : 1.0f,
                          raw.data() + layout.padded_index(c) * format.light_bytes_per_cell);
    }
    queue().enqueueWriteBuffer(a, CL_TRUE, 0, raw.size(), raw.data());
  }
};

void Simulation::check_fits(const Device& device, const GridSpec& grid, const SimulationParams& params) {
  // In double: a grid whose cell count overflows 64 bits must still be refused with a sensible message.
  const MemoryNeeds needs = memory_needs(grid.dims, params);
  const double limit = 1.8e19;  // beyond uint64_t
  device.impl().check_allocation(
      "a " + std::to_string(grid.dims.x) + "x" + std::to_string(grid.dims.y) + "x" + std::to_string(grid.dims.z) +
          " grid with " + to_string(params.storage) + " storage (two light buffers" +
          (params.visibility ? std::string(", two visibility and two nearest-light buffers") : std::string()) +
          " and one flag byte per cell)",
      needs.light > limit ? UINT64_MAX : static_cast<std::uint64_t>(needs.light),
      needs.total > limit ? UINT64_MAX : static_cast<std::uint64_t>(needs.total));
}

Simulation::Simulation(Device device, const GridSpec& grid, std::vector<std::uint8_t> solid,
                       const SimulationParams& params)
    : state_(std::make_unique<State>(std::move(device))) {
  params.validate();
  if (solid.size() != grid.cell_count()) {
    throw UsageError("solid mask has " + std::to_string(solid.size()) + " cells but the grid has " +
                     std::to_string(grid.cell_count()));
  }
  if (grid.cell_count() == 0) throw UsageError("the grid has no cells");
  State& s = *state_;
  s.grid = grid;
  s.solid = std::move(solid);
  s.params = params;
  with_device_errors(("creating the simulation on " + s.dev().info.name).c_str(), [&] {
    s.layout = GridLayout(grid.dims);
    s.allocate_light();
    s.flags = DeviceBuffer<std::uint8_t>(s.dev(), s.padded_cells(), CL_MEM_READ_ONLY);
    s.change = DeviceBuffer<cl_uint>(s.dev(), 1);
    s.build_kernels();
    s.upload_flags();
    s.reset();
  });
}

Simulation::~Simulation() = default;
Simulation::Simulation(Simulation&&) noexcept = default;
Simulation& Simulation::operator=(Simulation&&) noexcept = default;

void Simulation::set_params(const SimulationParams& params) {
  params.validate();
  State& s = *state_;
  with_device_errors("changing simulation parameters", [&] {
    const bool reallocate = params.storage != s.params.storage || params.visibility != s.params.visibility;
    const bool neighbours_change = params.neighbours != s.params.neighbours;
    const bool keep_visibility = params.visibility && s.params.visibility;
    std::vector<float> light, visibility;
    std::vector<std::int32_t> nearest;
    if (reallocate) light = s.download();
    if (reallocate && keep_visibility) {
      visibility = s.download_visibility();
      nearest = s.download_nearest();
    }
    s.params = params;
    s.build_kernels();
    if (reallocate) {
      // New buffers: their halo must be cleared (it is read, never written) before the light goes back in.
      s.allocate_light();
      s.clear_buffers();
      s.upload(light);
      if (s.params.visibility) {
        s.reset_visibility();  // both buffers, halo included (V = 1 there)
        if (keep_visibility) s.upload_visibility(visibility, nearest);
      }
    }
    if (neighbours_change) s.upload_flags();
  });
}

const SimulationParams& Simulation::params() const { return state_->params; }

void Simulation::set_lights(const std::vector<Light>& lights) {
  State& s = *state_;
  s.placements = place_lights(s.grid, s.solid, lights);
  s.injection = injection_from(s.grid, s.placements);
  with_device_errors("uploading lights", [&] { s.upload_injection(); });
}

const std::vector<LightPlacement>& Simulation::light_placements() const { return state_->placements; }

void Simulation::set_held_cells(const Injection& held) {
  State& s = *state_;
  if (held.colors.size() != held.cells.size() || held.lights.size() != held.cells.size()) {
    throw UsageError("held cells: cells, colours and lights differ in length");
  }
  const auto cells = static_cast<std::int64_t>(s.grid.cell_count());
  for (std::size_t n = 0; n < held.cells.size(); ++n) {
    if (held.cells[n] < 0 || held.cells[n] >= cells || (n > 0 && held.cells[n] <= held.cells[n - 1])) {
      throw UsageError("held cells: cell " + std::to_string(held.cells[n]) +
                       " is outside the grid or not in ascending order");
    }
    const glm::vec3& c = held.colors[n];
    if (!(c.x >= 0.0f && c.y >= 0.0f && c.z >= 0.0f) || !std::isfinite(c.x + c.y + c.z)) {
      throw UsageError("held cells: the colour of cell " + std::to_string(held.cells[n]) +
                       " is negative or not finite");
    }
  }
  s.placements.clear();
  s.injection = held;
  with_device_errors("uploading held cells", [&] { s.upload_injection(); });
}

void Simulation::reset() {
  with_device_errors("resetting the simulation", [&] { state_->reset(); });
}

void Simulation::step(int updates) {
  State& s = *state_;
  with_device_errors("running an update", [&] {
    for (int u = 0; u < updates; ++u) {
      s.enqueue_update();
      s.swap_buffers();
      ++s.updates;
    }
  });
}

float Simulation::step_measuring_change() {
  State& s = *state_;
  return with_device_errors("running an update", [&] {
    s.enqueue_update();
    const float change = s.measure_change();
    s.swap_buffers();
    ++s.updates;
    return change;
  });
}

ConvergenceReport Simulation::run_until_converged(float tolerance, int max_updates) {
  ConvergenceReport report;
  while (report.updates < max_updates) {
    report.last_change = step_measuring_change();
    ++report.updates;
    if (report.last_change < tolerance) {
      report.converged = true;
      break;
    }
  }
  return report;
}

void Simulation::finish() {
  with_device_errors("waiting for updates", [&] { state_->queue().finish(); });
}

void Simulation::set_solid(std::vector<std::uint8_t> solid) {
  State& s = *state_;
  if (solid.size() != s.grid.cell_count()) {
    throw UsageError("set_solid: the solid mask has " + std::to_string(solid.size()) + " cells, the grid " +
                     std::to_string(s.grid.cell_count()));
  }
  with_device_errors("changing the solid mask", [&] {
    std::vector<float> light = s.download();
    for (std::size_t c = 0; c < solid.size(); ++c) {
      if (solid[c] != 0 && s.solid[c] == 0) light[3 * c] = light[3 * c + 1] = light[3 * c + 2] = 0.0f;
    }
    s.solid = std::move(solid);
    s.upload_flags();
    s.upload(light);
  });
}

void Simulation::set_light(const std::vector<float>& rgb) {
  if (rgb.size() != state_->cells() * 3) {
    throw UsageError("set_light: expected " + std::to_string(state_->cells() * 3) + " floats, got " +
                     std::to_string(rgb.size()));
  }
  // Light is never negative: the stored sign marks solid cells (irvol/layout.hpp).
  for (std::size_t i = 0; i < rgb.size(); ++i) {
    if (!(rgb[i] >= 0.0f) || !std::isfinite(rgb[i])) {
      throw UsageError("set_light: value " + std::to_string(rgb[i]) + " at cell " + std::to_string(i / 3) +
                       ", channel " + std::to_string(i % 3) + ": light must be finite and not negative");
    }
  }
  with_device_errors("uploading light", [&] { state_->upload(rgb); });
}

std::vector<float> Simulation::download_light() const {
  return with_device_errors("reading the light back", [&] { return state_->download(); });
}

std::vector<glm::vec3> Simulation::lookup(const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                          const LookupOptions& options) const {
  State& s = *state_;
  if (points.empty()) return {};
  std::vector<glm::vec3> grid_points, grid_normals;
  world_to_grid_samples(s.grid, points, normals, grid_points, grid_normals);
  return with_device_errors("looking up irradiance", [&] {
    LookupKernel kernel(
        s.dev().program("lookup.cl", s.variant.storage_options + (options.normal_aware ? " -DNORMAL_AWARE" : "")),
        "lookup");
    std::vector<cl_float4> p(points.size()), n(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      p[i] = {{grid_points[i].x, grid_points[i].y, grid_points[i].z, 0.0f}};
      n[i] = {{grid_normals[i].x, grid_normals[i].y, grid_normals[i].z, 0.0f}};
    }
    DeviceBuffer<cl_float4> points_buffer(s.dev(), p.size(), CL_MEM_READ_ONLY);
    DeviceBuffer<cl_float4> normals_buffer(s.dev(), n.size(), CL_MEM_READ_ONLY);
    DeviceBuffer<cl_float4> out(s.dev(), p.size(), CL_MEM_WRITE_ONLY);
    points_buffer.write(s.queue(), p);
    normals_buffer.write(s.queue(), n);
    kernel.bind(s.a, s.flags.get(), s.grid.dims.x, s.grid.dims.y, s.grid.dims.z, static_cast<cl_int>(s.layout.pitch()),
                static_cast<cl_long>(s.layout.plane()), points_buffer.get(), normals_buffer.get(),
                options.normal_offset_cells, static_cast<cl_int>(p.size()), out.get());
    s.dev().enqueue(kernel.get(), cl::NDRange(p.size()), cl::NullRange);
    const std::vector<cl_float4> values = out.read(s.queue());
    std::vector<glm::vec3> result(values.size());
    for (std::size_t i = 0; i < values.size(); ++i)
      result[i] = glm::vec3(values[i].s[0], values[i].s[1], values[i].s[2]);
    return result;
  });
}

std::vector<float> Simulation::download_visibility() const {
  if (!state_->params.visibility) throw UsageError("download_visibility: the visibility extension is off");
  return with_device_errors("reading visibility back", [&] { return state_->download_visibility(); });
}

std::vector<std::int32_t> Simulation::download_nearest() const {
  if (!state_->params.visibility) throw UsageError("download_nearest: the visibility extension is off");
  return with_device_errors("reading nearest lights back", [&] { return state_->download_nearest(); });
}

void Simulation::set_profiling(bool on) {
  state_->profiling = on;
  if (!on) state_->events.clear();
}

double Simulation::profiled_seconds() {
  State& s = *state_;
  return with_device_errors("reading profiling events", [&] {
    s.queue().finish();
    double seconds = 0.0;
    for (const std::vector<cl::Event>& group : s.events) seconds += span_seconds(group);
    s.events.clear();
    return seconds;
  });
}

void Simulation::copy_light_to(SharedGlBuffer& target, LightTexels texels) const {
  // The argument list of kernels/interop.cl's light_to_rgba16f and light_to_rgba32f.
  using LightToTexelsKernel = TypedKernel<cl::Buffer, cl_int, cl_int, cl_int, cl_int, cl_long, cl::Buffer>;
  State& s = *state_;
  SharedGlBuffer::Impl& t = target.impl();
  if (&t.device.impl() != &s.dev()) {
    throw UsageError("copy_light_to: OpenGL buffer " + std::to_string(t.name) +
                     " was shared with another OpenCL context than this simulation's");
  }
  const std::size_t needed = s.cells() * bytes_per_texel(texels);
  if (t.bytes < needed) {
    throw UsageError("copy_light_to: OpenGL buffer " + std::to_string(t.name) + " holds " + std::to_string(t.bytes) +
                     " bytes, the grid needs " + std::to_string(needed));
  }
  with_device_errors("copying the light into an OpenGL buffer", [&] {
    if (t.program_options != s.variant.storage_options || !t.program()) {
      t.program = s.dev().program("interop.cl", s.variant.storage_options);
      t.program_options = s.variant.storage_options;
    }
    LightToTexelsKernel kernel(t.program, texels == LightTexels::Rgba16F ? "light_to_rgba16f" : "light_to_rgba32f");
    kernel.bind(s.a, s.grid.dims.x, s.grid.dims.y, s.grid.dims.z, static_cast<cl_int>(s.layout.pitch()),
                static_cast<cl_long>(s.layout.plane()), t.buffer);
    const std::vector<cl::Memory> objects{t.buffer};
    s.queue().enqueueAcquireGLObjects(&objects);
    try {
      s.dev().enqueue(kernel.get(),
                      cl::NDRange(static_cast<std::size_t>(s.grid.dims.x), static_cast<std::size_t>(s.grid.dims.y),
                                  static_cast<std::size_t>(s.grid.dims.z)));
    } catch (const cl::Error&) {
      s.queue().enqueueReleaseGLObjects(&objects);  // OpenGL gets the buffer back even when the copy fails
      throw;
    }
    s.queue().enqueueReleaseGLObjects(&objects);
    s.queue().finish();
  });
}

int Simulation::updates_run() const { return state_->updates; }
int Simulation::update_slabs() const {
  const std::size_t slabs = state_->variant.slabs.size();
  return slabs == 0 ? 1 : static_cast<int>(slabs);
}
std::string Simulation::variant_description() const { return state_->variant.description(state_->params); }
const GridSpec& Simulation::grid() const { return state_->grid; }
const std::vector<std::uint8_t>& Simulation::solid() const { return state_->solid; }
const DeviceInfo& Simulation::device_info() const { return state_->dev().info; }

}  // namespace irvol
