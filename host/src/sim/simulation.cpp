#include "irvol/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <utility>

#include "cl/device_impl.hpp"
#include "irvol/error.hpp"
#include "irvol/reference.hpp"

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

KernelKind parse_kernel(const std::string& name) {
  if (name == "blur") return KernelKind::Blur;
  if (name == "contribution") return KernelKind::Contribution;
  if (name == "final") return KernelKind::Final;
  throw UsageError("unknown kernel '" + name + "': expected blur, contribution or final");
}

std::string to_string(Storage storage) { return storage == Storage::Half ? "half" : "float"; }

Storage parse_storage(const std::string& name) {
  if (name == "float") return Storage::Float;
  if (name == "half") return Storage::Half;
  throw UsageError("unknown storage '" + name + "': expected float or half");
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

std::string SimulationParams::build_options() const {
  std::string options;
  switch (kernel) {
    case KernelKind::Blur:
      options = "-DKERNEL_BLUR";
      break;
    case KernelKind::Contribution:
      options = "-DKERNEL_CONTRIBUTION";
      break;
    case KernelKind::Final:
      options = "-DKERNEL_FINAL";
      break;
  }
  options += " -DNEIGHBOURS=" + std::to_string(neighbours) + " -DRUN=4";
  if (storage == Storage::Half) options += " -DSTORAGE_HALF";
  if (visibility) options += " -DVISIBILITY";
  if (visibility && visibility_two_pass) options += " -DVISIBILITY_TWO_PASS";
  return options;
}

namespace {
std::size_t bytes_per_cell(Storage storage) { return storage == Storage::Half ? 4 * sizeof(std::uint16_t) : 4 * sizeof(float); }
std::size_t visibility_bytes_per_cell(Storage storage) { return storage == Storage::Half ? sizeof(std::uint16_t) : sizeof(float); }
constexpr std::size_t kReduceGroup = 64;
constexpr int kCellsPerWorkItem = 4;  // RUN in kernels/diffuse.cl
constexpr std::size_t kMinCellsPerSlab = 65536;  // see State::slabs()
constexpr int kPrefetchRows = 4;  // PREFETCH_ROWS: within the 16-row work-group; 2-8 rows and 1024-16384 cells measured
constexpr std::uint8_t kFlagSolid = 0x80;  // as FLAG_SOLID and FLAG_HALO in kernels/grid.clh
constexpr std::uint8_t kFlagHalo = 0x40;

// As HALO_X and padded_pitch() in kernels/grid.clh: rows start on 64-byte boundaries for the 4-cell runs.
constexpr std::size_t kHaloX = 4;
std::size_t padded_pitch(int nx) { return (static_cast<std::size_t>(nx) + kHaloX + 1 + 3) / 4 * 4; }

std::size_t padded_cell_count(const glm::ivec3& dims) {
  return padded_pitch(dims.x) * static_cast<std::size_t>(dims.y + 2) * static_cast<std::size_t>(dims.z + 2);
}

/// The work-group of the update kernels: x-contiguous rows, which PoCL vectorizes across work-items and GPUs
/// coalesce; the global range is rounded up to it. IRVOL_WORK_GROUP=X,Y overrides (for tuning).
glm::ivec3 work_group_for(const glm::ivec3& dims, const DeviceInfo& info) {
  static const glm::ivec3 from_environment = [] {
    const char* text = std::getenv("IRVOL_WORK_GROUP");
    glm::ivec3 g(0);
    if (text != nullptr && std::sscanf(text, "%d,%d", &g.x, &g.y) == 2 && g.x > 0 && g.y > 0) {
      g.z = 1;
      return g;
    }
    return glm::ivec3(0);
  }();
  if (from_environment.x > 0) return from_environment;
  if (info.is_gpu) return {32, 4, 1};
  // On a CPU one thread runs a whole work-group: 16 rows of it keep the stencil's y neighbours in that
  // core's cache, where work-groups of one row alternated between cores (1.05x at 128^3, 1.17-1.20x at 256^3).
  const int x = std::min(64, (dims.x + 7) / 8 * 8);
  return {x, 16, 1};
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
  std::vector<std::uint8_t> solid;
  SimulationParams params;
  std::vector<LightPlacement> placements;
  Injection injection;

  cl::Buffer a, b;  // a: last written (read by the next update); b: written by the next update
  // The visibility extension's V and nearest light, double-buffered with the light (only with visibility).
  cl::Buffer vis_a, vis_b, near_a, near_b;
  DeviceBuffer<std::uint8_t> flags;
  DeviceBuffer<cl_long> inject_cells;  // padded indices
  DeviceBuffer<cl_float4> inject_colors;
  DeviceBuffer<std::int32_t> inject_lights;
  DeviceBuffer<cl_int4> light_cell_table;  // Q per light; read only at the indices cells hold
  std::size_t light_count = 0;
  DeviceBuffer<cl_uint> change;
  cl::Kernel diffuse, inject, clear_light, reduce, init_visibility, inject_visibility, update_visibility;
  bool profiling = false;
  /// While profiling, the events of the update's launches, grouped: the launches of one group ran side by
  /// side (an update's slabs), so a group counts from its first start to its last end.
  std::vector<std::vector<cl::Event>> events;

  /// Launches an update's kernel, keeping its event while profiling.
  void launch(const cl::Kernel& kernel, const cl::NDRange& global, const cl::NDRange& local = cl::NullRange) {
    cl::Event event;
    dev().enqueue(kernel, global, local, profiling ? &event : nullptr);
    if (profiling) events.push_back({event});
  }

  /// The planes [first, end) of each core's slab of an update, or none (empty: the whole device updates the
  /// whole grid, its runtime handing work-groups to whichever core is free). A core that keeps its planes
  /// re-reads its own writes from its own cache, but PoCL 3.1 often runs the two cores' launches one after the
  /// other (README, "Performance"), so slabs trade parallel work for cache locality. That pays only where an
  /// update is bound by moving light between caches: float storage, 6 neighbours, blur or contribution
  /// (1.2-1.7x at 64^3 and 1.1-1.3x at 128^3 in most runs on this project's 2-core machine), and only while each
  /// core's share of the light fits in a cache (0.8-0.9x at 256^3) and an update has at least kMinCellsPerSlab
  /// cells per core (the split's extra commands cost ~20 us). Half storage, 18 and 26 neighbours and the final
  /// kernel, bound by instructions, measured 0.8-1.0x. IRVOL_CORE_SLABS=force splits every update (tests).
  std::vector<std::pair<int, int>> slabs() const {
    const auto cores = static_cast<int>(dev().core_queues.size());
    if (cores < 2 || grid.dims.z < 2 * cores) return {};
    if (!dev().force_core_slabs) {
      const bool cache_bound = params.storage == Storage::Float && params.neighbours == 6 &&
                               params.kernel != KernelKind::Final;
      if (!cache_bound) return {};
      if (cells() < static_cast<std::size_t>(cores) * kMinCellsPerSlab) return {};
      if (light_bytes() > static_cast<std::uint64_t>(cores) * cache_bytes()) return {};
    }
    std::vector<std::pair<int, int>> out;
    for (int s = 0; s < cores; ++s) {
      out.emplace_back(static_cast<int>(std::int64_t{grid.dims.z} * s / cores),
                       static_cast<int>(std::int64_t{grid.dims.z} * (s + 1) / cores));
    }
    return out;
  }
  int updates = 0;

  Device::Impl& dev() const { return device.impl(); }
  cl::CommandQueue& queue() const { return dev().queue; }
  std::size_t cells() const { return grid.cell_count(); }
  /// The stored grid has a one-cell halo (kernels/grid.clh): (nx+2)(ny+2)(nz+2) cells.
  std::size_t padded_cells() const { return padded_cell_count(grid.dims); }
  std::size_t padded(std::size_t interior) const {
    const auto nx = static_cast<std::size_t>(grid.dims.x);
    const auto ny = static_cast<std::size_t>(grid.dims.y);
    const std::size_t i = interior % nx;
    const std::size_t j = (interior / nx) % ny;
    const std::size_t k = interior / (nx * ny);
    return (i + kHaloX) + padded_pitch(grid.dims.x) * ((j + 1) + (ny + 2) * (k + 1));
  }
  std::size_t light_bytes() const { return padded_cells() * bytes_per_cell(params.storage); }

  /// Software prefetch (kernels/grid.clh) pays where the light does not fit in the cache, and only PoCL's
  /// clang compiles __builtin_prefetch for a CPU.
  bool prefetch_leading_plane() const {
    const DeviceInfo& info = dev().info;
    if (info.is_gpu || !info.is_pocl) return false;
    return light_bytes() > cache_bytes();
  }
  /// The device's global memory cache, or 32 MiB (a server L3) where it reports none (PoCL).
  std::uint64_t cache_bytes() const {
    const DeviceInfo& info = dev().info;
    return info.global_mem_cache_bytes > 0 ? info.global_mem_cache_bytes : (std::uint64_t{32} << 20);
  }

  void build_kernels() {
    std::string options = params.build_options();
    if (prefetch_leading_plane()) options += " -DPREFETCH_ROWS=" + std::to_string(kPrefetchRows);
    // Light below 2^-126 (float denormals) is zero for every purpose; computing with it was not free: the
    // leading edge of the light, where values underflow, cost 1.07x at 128^3 with one light on PoCL. Half
    // storage is unaffected (its small values are normal floats once converted).
    options += " -cl-denorms-are-zero";
    // PoCL compiles with clang, which knows _Float16 vectors: 16-wide half conversions (kernels/grid.clh). Not
    // for the final kernel: LLVM narrows its comparisons of converted halves to half comparisons, which x86
    // without AVX512-FP16 runs one element at a time (final/6 took 12x as long, final/18 21x).
    if (params.storage == Storage::Half && params.kernel != KernelKind::Final && dev().info.is_pocl && !dev().info.is_gpu) {
      options += " -DCLANG_FLOAT16";
    }
    cl::Program diffuse_program = dev().program("diffuse.cl", options);
    diffuse = cl::Kernel(diffuse_program, "diffuse");
    inject = cl::Kernel(diffuse_program, "inject");
    clear_light = cl::Kernel(diffuse_program, "clear_light");
    if (params.visibility) {
      init_visibility = cl::Kernel(diffuse_program, "init_visibility");
      inject_visibility = cl::Kernel(diffuse_program, "inject_visibility");
      if (params.visibility_two_pass) update_visibility = cl::Kernel(diffuse_program, "update_visibility");
    }
    reduce = cl::Kernel(dev().program("reduce.cl", params.storage == Storage::Half ? "-DSTORAGE_HALF" : ""), "max_abs_diff");
  }

  /// The interior's flags (count and solid bit, as the reference computes them) inside a solid halo.
  void upload_flags() {
    const std::vector<std::uint8_t> interior = cell_flags(grid.dims, solid, params.neighbours);
    std::vector<std::uint8_t> padded_flags(padded_cells(), kFlagSolid | kFlagHalo);
    for (std::size_t c = 0; c < interior.size(); ++c) padded_flags[padded(c)] = interior[c];
    flags.write(queue(), padded_flags);
  }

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
      padded_cells_of_injection[n] = static_cast<cl_long>(padded(static_cast<std::size_t>(injection.cells[n])));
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
    // Rounded up to whole work-groups of 64: left to itself PoCL may run thousands of one-item groups.
    const std::size_t group = 64;
    const cl::NDRange range((end - first + group - 1) / group * group);
    const auto count = static_cast<cl_int>(end);  // the kernels skip work-items from `end` on
    const auto run = [&](const cl::Kernel& kernel) {
      if (core == nullptr) {
        launch(kernel, range, cl::NDRange(group));
        return;
      }
      cl::Event event;
      dev().enqueue_on(*core, kernel, range, cl::NDRange(group), nullptr, &event);
      core_events->push_back(event);
    };
    inject.setArg(0, target);
    inject.setArg(1, inject_cells.get());
    inject.setArg(2, inject_colors.get());
    inject.setArg(3, static_cast<cl_int>(first));
    inject.setArg(4, count);
    run(inject);
    if (params.visibility && visibility != nullptr) {
      inject_visibility.setArg(0, *visibility);
      inject_visibility.setArg(1, *nearest);
      inject_visibility.setArg(2, inject_cells.get());
      inject_visibility.setArg(3, inject_lights.get());
      inject_visibility.setArg(4, static_cast<cl_int>(first));
      inject_visibility.setArg(5, count);
      run(inject_visibility);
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

  void enqueue_update() {
    // diffuse updates a run of kCellsPerWorkItem cells along x per work-item; update_visibility one cell.
    const int runs = (grid.dims.x + kCellsPerWorkItem - 1) / kCellsPerWorkItem;
    const glm::ivec3 group = work_group_for(glm::ivec3(runs, grid.dims.y, grid.dims.z), dev().info);
    const auto round_up = [](int n, int m) { return static_cast<std::size_t>((n + m - 1) / m * m); };
    const cl::NDRange run_range(round_up(runs, group.x), round_up(grid.dims.y, group.y),
                                static_cast<std::size_t>(grid.dims.z));
    const cl::NDRange range(round_up(grid.dims.x, group.x), round_up(grid.dims.y, group.y),
                            static_cast<std::size_t>(grid.dims.z));
    const cl::NDRange local(static_cast<std::size_t>(group.x), static_cast<std::size_t>(group.y), 1);
    const std::vector<std::pair<int, int>> planes = slabs();
    if (params.visibility && params.visibility_two_pass) {
      update_visibility.setArg(0, flags.get());
      update_visibility.setArg(1, static_cast<cl_int>(grid.dims.x));
      update_visibility.setArg(2, static_cast<cl_int>(grid.dims.y));
      update_visibility.setArg(3, static_cast<cl_int>(grid.dims.z));
      update_visibility.setArg(4, cl_int{0});  // first_plane; each slab sets its own
      update_visibility.setArg(5, vis_a);
      update_visibility.setArg(6, vis_b);
      update_visibility.setArg(7, near_a);
      update_visibility.setArg(8, near_b);
      update_visibility.setArg(9, light_cell_table.get());
      update_visibility.setArg(10, static_cast<cl_int>(light_count));
      if (planes.empty()) launch(update_visibility, range, local);
    }
    diffuse.setArg(0, a);
    diffuse.setArg(1, b);
    diffuse.setArg(2, flags.get());
    diffuse.setArg(3, static_cast<cl_int>(grid.dims.x));
    diffuse.setArg(4, static_cast<cl_int>(grid.dims.y));
    diffuse.setArg(5, static_cast<cl_int>(grid.dims.z));
    diffuse.setArg(6, cl_int{0});  // first_plane; each slab sets its own
    diffuse.setArg(7, params.preservation);
    if (params.visibility) {
      diffuse.setArg(8, vis_a);
      diffuse.setArg(9, vis_b);
      diffuse.setArg(10, near_a);
      diffuse.setArg(11, near_b);
      diffuse.setArg(12, light_cell_table.get());
      diffuse.setArg(13, static_cast<cl_int>(light_count));
      diffuse.setArg(14, params.visibility_threshold);
    }
    if (planes.empty()) {
      launch(diffuse, run_range, local);
      enqueue_inject(b, &vis_b, &near_b);
    } else {
      const std::vector<cl::Event> slabs_done = enqueue_slabs(planes, run_range, range, local);
      queue().enqueueBarrierWithWaitList(&slabs_done);
    }
  }

  /// The update as one launch per core, each core the same planes every update (core_sub_devices in
  /// host/src/cl/device.cpp says why) and then the injection into those planes, after everything queued
  /// before on the device's queue; returns each core's last event, which the next command on that queue must
  /// wait for. Every cell is computed as in one launch, so the results are the same.
  std::vector<cl::Event> enqueue_slabs(const std::vector<std::pair<int, int>>& planes, const cl::NDRange& run_range,
                                       const cl::NDRange& range, const cl::NDRange& local) {
    cl::Event ready;
    queue().enqueueMarkerWithWaitList(nullptr, &ready);
    const std::vector<cl::Event> after_ready{ready};
    std::vector<cl::Event> done;
    std::vector<cl::Event> profiled;
    for (std::size_t s = 0; s < planes.size(); ++s) {
      cl::CommandQueue& core = dev().core_queues[s];
      const auto first_plane = static_cast<cl_int>(planes[s].first);
      const auto depth = static_cast<std::size_t>(planes[s].second - planes[s].first);
      const std::vector<cl::Event>* wait = &after_ready;
      if (params.visibility && params.visibility_two_pass) {
        cl::Event event;
        update_visibility.setArg(4, first_plane);
        dev().enqueue_on(core, update_visibility, cl::NDRange(range[0], range[1], depth), local, wait, &event);
        profiled.push_back(event);
        wait = nullptr;  // the core's queue is in order: diffuse follows update_visibility
      }
      cl::Event event;
      diffuse.setArg(6, first_plane);
      dev().enqueue_on(core, diffuse, cl::NDRange(run_range[0], run_range[1], depth), local, wait, &event);
      profiled.push_back(event);
      // The core injects the lights of its own planes, cells it has just written and holds in its cache; the
      // device's queue then has one command less per update.
      const auto [first, end] = injection_cells_in(planes[s].first, planes[s].second);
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
    const std::size_t groups = std::clamp<std::size_t>((padded_cells() + kReduceGroup - 1) / kReduceGroup, 1, 1024);
    reduce.setArg(0, a);
    reduce.setArg(1, b);
    reduce.setArg(2, static_cast<cl_ulong>(padded_cells()));
    reduce.setArg(3, change.get());
    reduce.setArg(4, cl::Local(kReduceGroup * sizeof(float)));
    dev().enqueue(reduce, cl::NDRange(groups * kReduceGroup), cl::NDRange(kReduceGroup));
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

  std::size_t vis_bytes() const { return padded_cells() * visibility_bytes_per_cell(params.storage); }

  void allocate_light() {
    Simulation::check_fits(device, grid, params);
    a = dev().create_buffer(CL_MEM_READ_WRITE, light_bytes());
    b = dev().create_buffer(CL_MEM_READ_WRITE, light_bytes());
    if (params.visibility) {
      vis_a = dev().create_buffer(CL_MEM_READ_WRITE, vis_bytes());
      vis_b = dev().create_buffer(CL_MEM_READ_WRITE, vis_bytes());
      near_a = dev().create_buffer(CL_MEM_READ_WRITE, padded_cells() * sizeof(cl_int));
      near_b = dev().create_buffer(CL_MEM_READ_WRITE, padded_cells() * sizeof(cl_int));
    } else {
      vis_a = vis_b = near_a = near_b = cl::Buffer();
    }
  }

  void reset_visibility() {
    if (!params.visibility) return;
    for (cl::Buffer* vis : {&vis_a, &vis_b}) {
      cl::Buffer& nearest = vis == &vis_a ? near_a : near_b;
      init_visibility.setArg(0, flags.get());
      init_visibility.setArg(1, *vis);
      init_visibility.setArg(2, nearest);
      init_visibility.setArg(3, static_cast<cl_ulong>(padded_cells()));
      dev().enqueue(init_visibility, cl::NDRange(padded_cells()), cl::NullRange);
    }
  }

  /// Zero light in both buffers, the halo included.
  void clear_buffers() {
    for (cl::Buffer* buffer : {&a, &b}) {
      clear_light.setArg(0, *buffer);
      clear_light.setArg(1, flags.get());
      clear_light.setArg(2, static_cast<cl_ulong>(padded_cells()));
      dev().enqueue(clear_light, cl::NDRange(padded_cells()), cl::NullRange);
    }
  }

  void reset() {
    clear_buffers();
    reset_visibility();
    enqueue_inject(a, nullptr, nullptr);
    queue().finish();
    updates = 0;
  }

  std::vector<float> download_visibility() const {
    std::vector<float> v(cells());
    if (params.storage == Storage::Float) {
      std::vector<float> raw(padded_cells());
      queue().enqueueReadBuffer(vis_a, CL_TRUE, 0, vis_bytes(), raw.data());
      for (std::size_t c = 0; c < cells(); ++c) v[c] = raw[padded(c)];
    } else {
      std::vector<cl_half> raw(padded_cells());
      queue().enqueueReadBuffer(vis_a, CL_TRUE, 0, vis_bytes(), raw.data());
      for (std::size_t c = 0; c < cells(); ++c) v[c] = half_to_float(raw[padded(c)]);
    }
    return v;
  }

  std::vector<std::int32_t> download_nearest() const {
    std::vector<std::int32_t> raw(padded_cells());
    queue().enqueueReadBuffer(near_a, CL_TRUE, 0, padded_cells() * sizeof(cl_int), raw.data());
    std::vector<std::int32_t> n(cells());
    for (std::size_t c = 0; c < cells(); ++c) n[c] = raw[padded(c)];
    return n;
  }

  /// Replaces the interior's V and nearest lights; the halo keeps V = 1 and no nearest light.
  void upload_visibility(const std::vector<float>& v, const std::vector<std::int32_t>& n) {
    if (params.storage == Storage::Float) {
      std::vector<float> raw(padded_cells(), 1.0f);
      for (std::size_t c = 0; c < cells(); ++c) raw[padded(c)] = v[c];
      queue().enqueueWriteBuffer(vis_a, CL_TRUE, 0, vis_bytes(), raw.data());
    } else {
      std::vector<cl_half> raw(padded_cells(), float_to_half(1.0f));
      for (std::size_t c = 0; c < cells(); ++c) raw[padded(c)] = float_to_half(round_to_half(v[c]));
      queue().enqueueWriteBuffer(vis_a, CL_TRUE, 0, vis_bytes(), raw.data());
    }
    std::vector<std::int32_t> raw(padded_cells(), -1);
    for (std::size_t c = 0; c < cells(); ++c) raw[padded(c)] = n[c];
    queue().enqueueWriteBuffer(near_a, CL_TRUE, 0, padded_cells() * sizeof(cl_int), raw.data());
  }

  /// Light as float RGB triples, converting from half where needed.
  std::vector<float> download() const {
    std::vector<float> rgb(cells() * 3);
    if (params.storage == Storage::Float) {
      std::vector<float> raw(padded_cells() * 4);
      queue().enqueueReadBuffer(a, CL_TRUE, 0, light_bytes(), raw.data());
      // Solid cells hold their light negated (kernels/grid.clh).
      for (std::size_t c = 0; c < cells(); ++c) {
        for (int ch = 0; ch < 3; ++ch) rgb[c * 3 + ch] = std::fabs(raw[padded(c) * 4 + ch]);
      }
    } else {
      std::vector<cl_half> raw(padded_cells() * 4);
      queue().enqueueReadBuffer(a, CL_TRUE, 0, light_bytes(), raw.data());
      for (std::size_t c = 0; c < cells(); ++c) {
        for (int ch = 0; ch < 3; ++ch) rgb[c * 3 + ch] = std::fabs(half_to_float(raw[padded(c) * 4 + ch]));
      }
    }
    return rgb;
  }

  void upload(const std::vector<float>& rgb) {
    // Solid cells hold their light negated, and the fourth value is 0 (kernels/grid.clh); the halo stays zero.
    if (params.storage == Storage::Float) {
      std::vector<float> raw(padded_cells() * 4, 0.0f);
      for (std::size_t c = 0; c < cells(); ++c) {
        const float sign = solid[c] ? -1.0f : 1.0f;
        for (int ch = 0; ch < 3; ++ch) raw[padded(c) * 4 + ch] = rgb[c * 3 + ch] * sign;
      }
      queue().enqueueWriteBuffer(a, CL_TRUE, 0, light_bytes(), raw.data());
    } else {
      std::vector<cl_half> raw(padded_cells() * 4, 0);
      for (std::size_t c = 0; c < cells(); ++c) {
        const float sign = solid[c] ? -1.0f : 1.0f;
        for (int ch = 0; ch < 3; ++ch) {
          raw[padded(c) * 4 + ch] = float_to_half(round_to_half(rgb[c * 3 + ch]) * sign);
        }
      }
      queue().enqueueWriteBuffer(a, CL_TRUE, 0, light_bytes(), raw.data());
    }
  }

  /// Exact for values that round_to_half() produced (every half is a float).
  static cl_half float_to_half(float x) {
    std::uint32_t bits = 0;
    std::memcpy(&bits, &x, sizeof(bits));
    const std::uint32_t sign = (bits >> 16) & 0x8000u;
    const float magnitude = std::fabs(x);
    if (std::isnan(x)) return static_cast<cl_half>(sign | 0x7e00u);
    if (magnitude >= 65520.0f) return static_cast<cl_half>(sign | 0x7c00u);
    if (magnitude < std::ldexp(1.0f, -14)) {
      return static_cast<cl_half>(sign | static_cast<std::uint32_t>(std::nearbyint(std::ldexp(magnitude, 24))));
    }
    int exponent = 0;
    const float mantissa = std::frexp(magnitude, &exponent);  // magnitude = mantissa * 2^exponent, mantissa in [0.5, 1)
    const auto significand = static_cast<std::uint32_t>(std::nearbyint(std::ldexp(mantissa, 11)));  // 1024..2048
    const std::uint32_t biased = static_cast<std::uint32_t>(exponent - 1 + 15);
    return static_cast<cl_half>(sign | ((biased << 10) + (significand - 1024)));
  }

  static float half_to_float(cl_half h) {
    const std::uint32_t sign = (h & 0x8000u) ? 1u : 0u;
    const std::uint32_t exponent = (h >> 10) & 0x1fu;
    const std::uint32_t fraction = h & 0x3ffu;
    float value = 0.0f;
    if (exponent == 0) {
      value = std::ldexp(static_cast<float>(fraction), -24);
    } else if (exponent == 31) {
      value = fraction ? std::nanf("") : INFINITY;
    } else {
      value = std::ldexp(static_cast<float>(fraction + 1024), static_cast<int>(exponent) - 25);
    }
    return sign ? -value : value;
  }
};

void Simulation::check_fits(const Device& device, const GridSpec& grid, const SimulationParams& params) {
  // In double: a grid whose cell count overflows 64 bits must still be refused with a sensible message.
  // The stored grid has a one-cell halo on every side.
  const double cells = (static_cast<double>(grid.dims.x) + kHaloX + 4.0) * (static_cast<double>(grid.dims.y) + 2.0) *
                       (static_cast<double>(grid.dims.z) + 2.0);
  const double light = cells * static_cast<double>(bytes_per_cell(params.storage));
  const double visibility =
      params.visibility ? cells * static_cast<double>(visibility_bytes_per_cell(params.storage) + sizeof(std::int32_t)) : 0.0;
  const double total = 2.0 * (light + visibility) + cells;
  const double limit = 1.8e19;  // beyond uint64_t
  device.impl().check_allocation("a " + std::to_string(grid.dims.x) + "x" + std::to_string(grid.dims.y) + "x" +
                                     std::to_string(grid.dims.z) + " grid with " + to_string(params.storage) +
                                     " storage (two light buffers" + (params.visibility ? std::string(", two visibility and two nearest-light buffers") : std::string()) +
                                     " and one flag byte per cell)",
                                 light > limit ? UINT64_MAX : static_cast<std::uint64_t>(light),
                                 total > limit ? UINT64_MAX : static_cast<std::uint64_t>(total));
}

Simulation::Simulation(Device device, const GridSpec& grid, std::vector<std::uint8_t> solid, const SimulationParams& params)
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
  try {
    s.allocate_light();
    s.flags = DeviceBuffer<std::uint8_t>(s.dev(), s.padded_cells(), CL_MEM_READ_ONLY);
    s.change = DeviceBuffer<cl_uint>(s.dev(), 1);
    s.build_kernels();
    s.upload_flags();
    s.reset();
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "creating the simulation on " + s.dev().info.name);
  }
}

Simulation::~Simulation() = default;
Simulation::Simulation(Simulation&&) noexcept = default;
Simulation& Simulation::operator=(Simulation&&) noexcept = default;

void Simulation::set_params(const SimulationParams& params) {
  params.validate();
  State& s = *state_;
  try {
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
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "changing simulation parameters");
  }
}

const SimulationParams& Simulation::params() const { return state_->params; }

void Simulation::set_lights(const std::vector<PointLight>& lights) {
  State& s = *state_;
  s.placements = place_lights(s.grid, s.solid, lights);
  s.injection = injection_from(s.grid, s.placements);
  try {
    s.upload_injection();
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "uploading lights");
  }
}

const std::vector<LightPlacement>& Simulation::light_placements() const { return state_->placements; }

void Simulation::reset() {
  try {
    state_->reset();
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "resetting the simulation");
  }
}

void Simulation::step(int updates) {
  State& s = *state_;
  try {
    for (int u = 0; u < updates; ++u) {
      s.enqueue_update();
      s.swap_buffers();
      ++s.updates;
    }
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "running an update");
  }
}

float Simulation::step_measuring_change() {
  State& s = *state_;
  try {
    s.enqueue_update();
    const float change = s.measure_change();
    s.swap_buffers();
    ++s.updates;
    return change;
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "running an update");
  }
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
  try {
    state_->queue().finish();
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "waiting for updates");
  }
}

void Simulation::set_light(const std::vector<float>& rgb) {
  if (rgb.size() != state_->cells() * 3) {
    throw UsageError("set_light: expected " + std::to_string(state_->cells() * 3) + " floats, got " +
                     std::to_string(rgb.size()));
  }
  // Light is never negative: the stored sign marks solid cells (kernels/grid.clh).
  for (std::size_t i = 0; i < rgb.size(); ++i) {
    if (!(rgb[i] >= 0.0f) || !std::isfinite(rgb[i])) {
      throw UsageError("set_light: value " + std::to_string(rgb[i]) + " at cell " + std::to_string(i / 3) +
                       ", channel " + std::to_string(i % 3) + ": light must be finite and not negative");
    }
  }
  try {
    state_->upload(rgb);
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "uploading light");
  }
}

std::vector<float> Simulation::download_light() const {
  try {
    return state_->download();
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "reading the light back");
  }
}

std::vector<glm::vec3> Simulation::lookup(const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                          const LookupOptions& options) const {
  State& s = *state_;
  if (points.empty()) return {};
  std::vector<glm::vec3> grid_points, grid_normals;
  world_to_grid_samples(s.grid, points, normals, grid_points, grid_normals);
  try {
    const std::string defines = std::string(s.params.storage == Storage::Half ? "-DSTORAGE_HALF" : "") +
                                (options.normal_aware ? " -DNORMAL_AWARE" : "");
    cl::Kernel kernel(s.dev().program("lookup.cl", defines), "lookup");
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
    kernel.setArg(0, s.a);
    kernel.setArg(1, s.flags.get());
    kernel.setArg(2, static_cast<cl_int>(s.grid.dims.x));
    kernel.setArg(3, static_cast<cl_int>(s.grid.dims.y));
    kernel.setArg(4, static_cast<cl_int>(s.grid.dims.z));
    kernel.setArg(5, points_buffer.get());
    kernel.setArg(6, normals_buffer.get());
    kernel.setArg(7, options.normal_offset_cells);
    kernel.setArg(8, static_cast<cl_int>(p.size()));
    kernel.setArg(9, out.get());
    s.dev().enqueue(kernel, cl::NDRange(p.size()), cl::NullRange);
    const std::vector<cl_float4> values = out.read(s.queue());
    std::vector<glm::vec3> result(values.size());
    for (std::size_t i = 0; i < values.size(); ++i) result[i] = glm::vec3(values[i].s[0], values[i].s[1], values[i].s[2]);
    return result;
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "looking up irradiance");
  }
}

std::vector<float> Simulation::download_visibility() const {
  if (!state_->params.visibility) throw UsageError("download_visibility: the visibility extension is off");
  try {
    return state_->download_visibility();
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "reading visibility back");
  }
}

std::vector<std::int32_t> Simulation::download_nearest() const {
  if (!state_->params.visibility) throw UsageError("download_nearest: the visibility extension is off");
  try {
    return state_->download_nearest();
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "reading nearest lights back");
  }
}

void Simulation::set_profiling(bool on) {
  state_->profiling = on;
  if (!on) state_->events.clear();
}

double Simulation::profiled_seconds() {
  State& s = *state_;
  try {
    s.queue().finish();
    double seconds = 0.0;
    for (const std::vector<cl::Event>& group : s.events) {
      cl_ulong first_start = std::numeric_limits<cl_ulong>::max();
      cl_ulong last_end = 0;
      for (const cl::Event& e : group) {
        first_start = std::min(first_start, e.getProfilingInfo<CL_PROFILING_COMMAND_START>());
        last_end = std::max(last_end, e.getProfilingInfo<CL_PROFILING_COMMAND_END>());
      }
      if (last_end > first_start) seconds += 1e-9 * static_cast<double>(last_end - first_start);
    }
    s.events.clear();
    return seconds;
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "reading profiling events");
  }
}

int Simulation::updates_run() const { return state_->updates; }
int Simulation::update_slabs() const {
  const std::size_t slabs = state_->slabs().size();
  return slabs == 0 ? 1 : static_cast<int>(slabs);
}
const GridSpec& Simulation::grid() const { return state_->grid; }
const std::vector<std::uint8_t>& Simulation::solid() const { return state_->solid; }
const DeviceInfo& Simulation::device_info() const { return state_->dev().info; }
std::uint64_t Simulation::device_bytes() const {
  const State& s = *state_;
  const std::uint64_t visibility = s.params.visibility ? s.vis_bytes() + s.padded_cells() * sizeof(cl_int) : 0;
  return 2 * (s.light_bytes() + visibility) + s.padded_cells();
}

}  // namespace irvol
