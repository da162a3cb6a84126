// The gather volume on an OpenCL device (kernels/gather.cl): the computations of its references
// (host/src/reference/gather_reference.cpp), float for float where division is correctly rounded (the host asks for
// -cl-fp32-correctly-rounded-divide-sqrt where the device offers it).
//
// Every launch is one work-item per ray (the tables) or per cell, so no work-item loops more than 4096 rays or one
// march: llvmpipe ends a work-item's loops after 65535 iterations (docs/devices.md).
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "cl/clock.hpp"
#include "cl/device_impl.hpp"
#include "cl/launch.hpp"
#include "cl/typed_kernel.hpp"
#include "gather/gather_impl.hpp"
#include "irvol/error.hpp"
#include "irvol/gather.hpp"
#include "irvol/layout.hpp"
#include "surfaces/direct_light_device.hpp"
#include "surfaces/direct_light_impl.hpp"
#include "surfaces/march.hpp"
#include "surfaces/ray_frame.hpp"

namespace irvol {
namespace {

constexpr std::size_t kRoundUp = 64;
using direct::float4_of;

/// kernels/gather.cl's options: march.clh's defines (every solid cell blocks the rays; the sub-cell planes are
/// only for the lights' field) and the field's storage as StorageFormat defines it: its kernel variant
/// (StorageFormat::device_defines()) and, for half storage, FIELD_MAX, the largest value it keeps
/// (StorageFormat::largest_value, as a hexadecimal literal: exactly the host's float).
std::string build_options(Device::Impl& impl, const StorageFormat& format) {
  char margin[64];
  std::snprintf(margin, sizeof margin, "%af", static_cast<double>(direct::kPlaneMargin));
  std::string options = "-DOPEN_CELL=" + std::to_string(direct::kOpenCell) + " -DPLANE_MARGIN=" + margin +
                        " -DSUB_CELL_OCCLUDERS=1";
  if (!format.device_defines().empty()) options += " " + format.device_defines();
  if (format.storage == Storage::Half) {
    char largest[64];
    std::snprintf(largest, sizeof largest, "%af", static_cast<double>(format.largest_value));
    options += std::string(" -DFIELD_MAX=") + largest;
  }
  const cl_device_fp_config fp = impl.device.getInfo<CL_DEVICE_SINGLE_FP_CONFIG>();
  if ((fp & CL_FP_CORRECTLY_ROUNDED_DIVIDE_SQRT) != 0) options += " -cl-fp32-correctly-rounded-divide-sqrt";
  return options;
}

}  // namespace

struct GatherVolume::State {
  Device device;
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  GatherOptions options;
  GatherRays rays;
  std::vector<glm::vec3> albedo;
  std::vector<glm::vec3> direct;
  std::vector<std::int32_t> open_cells;
  std::size_t surfaces = 0;
  std::size_t cells = 0;
  int lights_per_chunk = 1;

  DeviceBuffer<cl_int> occluders;
  DeviceBuffer<cl_float4> planes;
  DeviceBuffer<cl_float4> sphere_dirs;
  DeviceBuffer<cl_int> surface_hits, probe_cells, probe_hits, fill_cells, probe_of, open_buffer;
  DeviceBuffer<cl_float4> open_packed;  // 3 per open cell: (world centre, 0), 0, (grid centre, 0)
  DeviceBuffer<cl_uchar> solid_buffer;
  DeviceBuffer<cl_float4> direct_buffer, albedo_buffer, incident_buffer, radiosity[2];
  DeviceBuffer<cl_float> field_float;    // 12 per cell, as 3 planes of float4
  DeviceBuffer<cl_ushort> field_half;    // the same as halves
  int current = 0;                       // radiosity[current] holds the radiosity
  std::vector<cl_float4> host_radiosity;  // a copy of radiosity[current], to measure a bounce's change
  int bounces = 0;
  double trace_seconds = 0.0;
  double last_seconds = 0.0;

  TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl::Buffer, cl::Buffer, cl_int, cl_int, cl_int,
              cl::Buffer>
      trace_surface, trace_probe;
  TypedKernel<cl::Buffer, cl_uint, cl_float, cl_uint, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer>
      bounce;
  TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl_float, cl_float, cl::Buffer, cl_uint, cl::Buffer>
      project;
  TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl_int, cl_int, cl_int, cl_int, cl_uint, cl::Buffer> fill;
  // kernels/direct.cl's direct_light built with -DLIGHT_FIELD.
  TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl::Buffer, cl_int, cl_int, cl_int, cl::Buffer>
      light_field;
  TypedKernel<cl::Buffer, cl::Buffer, cl_uint, cl_uint, cl_uint, cl::Buffer> sum_lights;
  TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl_int, cl_int, cl_int, cl::Buffer, cl::Buffer, cl_float, cl_uint,
              cl::Buffer>
      lookup;

  explicit State(Device d) : device(std::move(d)) {}

  const cl::Buffer& field() const {
    return options.storage == Storage::Half ? field_half.get() : field_float.get();
  }
  void clear_field(cl::CommandQueue& q) {
    if (options.storage == Storage::Half) {
      field_half.fill(q, cl_ushort(0));
    } else {
      field_float.fill(q, 0.0f);
    }
  }
  void project_field(Device::Impl& impl) {
    const cl_uint probes = static_cast<cl_uint>(rays.probe_cells.size());
    const float inv = 1.0f / static_cast<float>(rays.probe_rays);
    const float two_inv = 2.0f / static_cast<float>(rays.probe_rays);
    project.bind(probe_cells.get(), probes, probe_hits.get(), static_cast<cl_uint>(rays.probe_rays), sphere_dirs.get(),
                 inv, two_inv, radiosity[current].get(), static_cast<cl_uint>(cells), field());
    if (probes > 0) impl.enqueue(project.get(), cl::NDRange(round_up(probes, kRoundUp)));
    const cl_uint fills = static_cast<cl_uint>(rays.fill_cells.size());
    fill.bind(fill_cells.get(), fills, probe_of.get(), rays.lattice_stride, grid.dims.x, grid.dims.y, grid.dims.z,
              static_cast<cl_uint>(cells), field());
    if (fills > 0) impl.enqueue(fill.get(), cl::NDRange(round_up(fills, kRoundUp)));
  }
};

GatherVolume::GatherVolume(Device device, const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                           const SurfaceCells& surfaces, const GatherOptions& options)
    : state_(std::make_unique<State>(std::move(device))) {
  const auto started = std::chrono::steady_clock::now();
  options.validate();
  march::check_solid(grid, solid, "gather volume");
  march::check_surfaces(surfaces, "gather volume");
  State& st = *state_;
  st.grid = grid;
  st.solid = solid;
  st.options = options;
  st.surfaces = surfaces.size();
  st.cells = grid.cell_count();
  st.albedo = surfaces.albedo;
  st.direct.assign(surfaces.size(), glm::vec3(0.0f));
  st.lights_per_chunk = direct::lights_per_chunk(grid.dims);
  const std::size_t sr = static_cast<std::size_t>(options.surface_rays);
  const std::size_t pr = static_cast<std::size_t>(options.probe_rays);
  if (st.cells > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max()) ||
      st.surfaces * sr > std::numeric_limits<cl_uint>::max()) {
    throw UsageError("gather volume: " + std::to_string(st.cells) + " cells and " + std::to_string(st.surfaces) +
                     " surface cells are too many for one launch");
  }

  // Host-side tables, shared with the reference.
  const std::vector<std::int32_t> occluders = direct::occluder_map(grid, solid, surfaces);
  const std::vector<std::int32_t> surface_at = gather::surface_at_table(grid, solid, surfaces);
  gather::ProbeLayout layout = gather::probe_layout(grid, solid, options.lattice_stride);
  if (layout.probe_cells.size() * pr > std::numeric_limits<cl_uint>::max()) {
    throw UsageError("gather volume: " + std::to_string(layout.probe_cells.size()) + " probes x " + std::to_string(pr) +
                     " rays are too many for one launch");
  }
  st.rays.surface_rays = options.surface_rays;
  st.rays.probe_rays = options.probe_rays;
  st.rays.lattice_stride = options.lattice_stride;
  st.rays.probe_cells = layout.probe_cells;
  st.rays.fill_cells = layout.fill_cells;
  for (std::size_t c = 0; c < st.cells; ++c) {
    if (solid[c] == 0) st.open_cells.push_back(static_cast<std::int32_t>(c));
  }
  const std::vector<cl_float4> planes = direct::occluder_planes(grid, surfaces);
  std::vector<cl_float4> frames, normals, local, sphere, centres, albedo;
  frames.reserve(4 * st.surfaces);
  for (std::size_t s = 0; s < st.surfaces; ++s) {
    const surfaces::Frame f = surfaces::ray_frame(grid, solid, surfaces, s);
    frames.push_back(float4_of(f.start));
    frames.push_back(float4_of(f.t1));
    frames.push_back(float4_of(f.t2));
    frames.push_back(float4_of(f.n));
    normals.push_back(float4_of(surfaces.normal[s]));
    albedo.push_back(float4_of(surfaces.albedo[s]));
  }
  for (const glm::vec3& d : cosine_ray_directions(options.surface_rays)) local.push_back(float4_of(d));
  for (const glm::vec3& d : sphere_ray_directions(options.probe_rays)) sphere.push_back(float4_of(d));
  for (const std::int32_t c : st.open_cells) {
    const int i = c % grid.dims.x, j = (c / grid.dims.x) % grid.dims.y, k = c / (grid.dims.x * grid.dims.y);
    const glm::vec3 centre(static_cast<float>(i) + 0.5f, static_cast<float>(j) + 0.5f, static_cast<float>(k) + 0.5f);
    centres.push_back(float4_of(grid.grid_to_world_point(centre)));
    centres.push_back(float4_of(glm::vec3(0.0f)));
    centres.push_back(float4_of(centre));
  }

  Device::Impl& impl = st.device.impl();
  // kGatherCoefficients values per cell, each taking what one of light's four values takes in the storage format.
  const StorageFormat format = StorageFormat::of(options.storage);
  const std::uint64_t field_bytes =
      static_cast<std::uint64_t>(st.cells) * kGatherCoefficients * (format.light_bytes_per_cell / 4);
  const std::uint64_t table_bytes =
      static_cast<std::uint64_t>(st.surfaces * sr + layout.probe_cells.size() * pr) * sizeof(cl_int);
  const std::uint64_t grid_bytes = static_cast<std::uint64_t>(st.cells) * (3 * sizeof(cl_int) + 1) +
                                   static_cast<std::uint64_t>(st.open_cells.size()) * (sizeof(cl_int) + 48);
  const std::uint64_t surface_bytes = static_cast<std::uint64_t>(st.surfaces) * 16 * 11;
  const std::uint64_t total = field_bytes + table_bytes + grid_bytes + surface_bytes;
  impl.check_allocation("gather volume: the field", field_bytes, total);
  impl.check_allocation("gather volume: the ray tables", table_bytes, total);

  with_device_errors("setting up the gather volume", [&] {
    cl::Program program = impl.program("gather.cl", build_options(impl, format));
    cl::Program field_program = impl.program("direct.cl", direct::build_options(impl, st.lights_per_chunk, true) +
                                                              " -DLIGHT_FIELD");
    st.trace_surface = decltype(st.trace_surface)(program, "trace_surface_rays");
    st.trace_probe = decltype(st.trace_probe)(program, "trace_probe_rays");
    st.bounce = decltype(st.bounce)(program, "bounce");
    st.project = decltype(st.project)(program, "project_probes");
    st.fill = decltype(st.fill)(program, "fill_cells");
    st.light_field = decltype(st.light_field)(field_program, "direct_light");
    st.sum_lights = decltype(st.sum_lights)(program, "sum_light_chunks");
    st.lookup = decltype(st.lookup)(program, "directional_lookup");

    cl::CommandQueue& q = impl.queue;
    st.occluders = DeviceBuffer<cl_int>(impl, occluders.size(), CL_MEM_READ_ONLY);
    st.occluders.write(q, occluders);
    DeviceBuffer<cl_int> surface_at_buffer(impl, surface_at.size(), CL_MEM_READ_ONLY);
    surface_at_buffer.write(q, surface_at);
    DeviceBuffer<cl_float4> frame_buffer(impl, frames.size(), CL_MEM_READ_ONLY);
    frame_buffer.write(q, frames);
    DeviceBuffer<cl_float4> normal_buffer(impl, normals.size(), CL_MEM_READ_ONLY);
    normal_buffer.write(q, normals);
    DeviceBuffer<cl_float4> local_buffer(impl, local.size(), CL_MEM_READ_ONLY);
    local_buffer.write(q, local);
    st.planes = DeviceBuffer<cl_float4>(impl, planes.size(), CL_MEM_READ_ONLY);
    st.planes.write(q, planes);
    st.sphere_dirs = DeviceBuffer<cl_float4>(impl, sphere.size(), CL_MEM_READ_ONLY);
    st.sphere_dirs.write(q, sphere);
    st.probe_cells = DeviceBuffer<cl_int>(impl, layout.probe_cells.size(), CL_MEM_READ_ONLY);
    st.probe_cells.write(q, layout.probe_cells);
    st.fill_cells = DeviceBuffer<cl_int>(impl, layout.fill_cells.size(), CL_MEM_READ_ONLY);
    st.fill_cells.write(q, layout.fill_cells);
    st.probe_of = DeviceBuffer<cl_int>(impl, layout.probe_of.size(), CL_MEM_READ_ONLY);
    st.probe_of.write(q, layout.probe_of);
    st.open_buffer = DeviceBuffer<cl_int>(impl, st.open_cells.size(), CL_MEM_READ_ONLY);
    st.open_buffer.write(q, st.open_cells);
    st.open_packed = DeviceBuffer<cl_float4>(impl, centres.size(), CL_MEM_READ_ONLY);
    st.open_packed.write(q, centres);
    st.solid_buffer = DeviceBuffer<cl_uchar>(impl, solid.size(), CL_MEM_READ_ONLY);
    st.solid_buffer.write(q, solid);
    st.albedo_buffer = DeviceBuffer<cl_float4>(impl, albedo.size(), CL_MEM_READ_ONLY);
    st.albedo_buffer.write(q, albedo);
    st.direct_buffer = DeviceBuffer<cl_float4>(impl, st.surfaces, CL_MEM_READ_ONLY);
    st.incident_buffer = DeviceBuffer<cl_float4>(impl, st.surfaces);
    st.radiosity[0] = DeviceBuffer<cl_float4>(impl, st.surfaces);
    st.radiosity[1] = DeviceBuffer<cl_float4>(impl, st.surfaces);
    const cl_float4 zero{{0.0f, 0.0f, 0.0f, 0.0f}};
    st.direct_buffer.fill(q, zero);
    st.incident_buffer.fill(q, zero);
    st.radiosity[0].fill(q, zero);
    st.radiosity[1].fill(q, zero);
    st.host_radiosity.assign(st.surfaces, zero);
    if (options.storage == Storage::Half) {
      st.field_half = DeviceBuffer<cl_ushort>(impl, st.cells * kGatherCoefficients);
    } else {
      st.field_float = DeviceBuffer<cl_float>(impl, st.cells * kGatherCoefficients);
    }
    st.clear_field(q);

    st.surface_hits = DeviceBuffer<cl_int>(impl, st.surfaces * sr);
    st.probe_hits = DeviceBuffer<cl_int>(impl, layout.probe_cells.size() * pr);
    st.trace_surface.bind(frame_buffer.get(), static_cast<cl_uint>(st.surfaces), local_buffer.get(),
                          static_cast<cl_uint>(sr), st.occluders.get(), surface_at_buffer.get(), normal_buffer.get(),
                          grid.dims.x, grid.dims.y, grid.dims.z, st.surface_hits.get());
    if (st.surfaces > 0) impl.enqueue(st.trace_surface.get(), cl::NDRange(round_up(st.surfaces, kRoundUp), sr));
    st.trace_probe.bind(st.probe_cells.get(), static_cast<cl_uint>(layout.probe_cells.size()), st.sphere_dirs.get(),
                        static_cast<cl_uint>(pr), st.occluders.get(), surface_at_buffer.get(), normal_buffer.get(),
                        grid.dims.x, grid.dims.y, grid.dims.z, st.probe_hits.get());
    if (!layout.probe_cells.empty()) {
      impl.enqueue(st.trace_probe.get(), cl::NDRange(round_up(layout.probe_cells.size(), kRoundUp), pr));
    }
    st.rays.surface_hits = st.surface_hits.read(q);
    st.rays.probe_hits = st.probe_hits.read(q);
  });
  st.trace_seconds = seconds_since(started);
}

GatherVolume::~GatherVolume() = default;
GatherVolume::GatherVolume(GatherVolume&&) noexcept = default;
GatherVolume& GatherVolume::operator=(GatherVolume&&) noexcept = default;

void GatherVolume::set_direct(const std::vector<glm::vec3>& direct, bool keep_indirect) {
  State& st = *state_;
  if (direct.size() != st.surfaces) {
    throw UsageError("gather volume: direct light for " + std::to_string(direct.size()) + " surface cells, " +
                     std::to_string(st.surfaces) + " expected");
  }
  st.direct = direct;
  std::vector<glm::vec3> incident(st.surfaces, glm::vec3(0.0f));
  Device::Impl& impl = st.device.impl();
  with_device_errors("setting the direct light of the gather volume", [&] {
    if (keep_indirect) {
      const std::vector<cl_float4> e = st.incident_buffer.read(impl.queue);
      for (std::size_t s = 0; s < st.surfaces; ++s) incident[s] = glm::vec3(e[s].s[0], e[s].s[1], e[s].s[2]);
    }
    std::vector<cl_float4> d(st.surfaces), b(st.surfaces), e(st.surfaces);
    for (std::size_t s = 0; s < st.surfaces; ++s) {
      const glm::vec3& a = st.albedo[s];
      const glm::vec3& x = direct[s];
      const glm::vec3& y = incident[s];
      d[s] = float4_of(x);
      e[s] = float4_of(y);
      b[s] = float4_of(glm::vec3(a.x * (x.x + y.x), a.y * (x.y + y.y), a.z * (x.z + y.z)));
    }
    st.direct_buffer.write(impl.queue, d);
    st.incident_buffer.write(impl.queue, e);
    st.current = 0;
    st.radiosity[0].write(impl.queue, b);
    st.host_radiosity = std::move(b);
    st.clear_field(impl.queue);
    st.project_field(impl);
    impl.queue.finish();
  });
  st.bounces = 0;
}

float GatherVolume::bounce() {
  State& st = *state_;
  const auto started = std::chrono::steady_clock::now();
  Device::Impl& impl = st.device.impl();
  float change = 0.0f;
  with_device_errors("a bounce of the gather volume", [&] {
    const int next = 1 - st.current;
    st.bounce.bind(st.surface_hits.get(), static_cast<cl_uint>(st.options.surface_rays),
                   1.0f / static_cast<float>(st.options.surface_rays), static_cast<cl_uint>(st.surfaces),
                   st.radiosity[st.current].get(), st.direct_buffer.get(), st.albedo_buffer.get(),
                   st.incident_buffer.get(), st.radiosity[next].get());
    if (st.surfaces > 0) impl.enqueue(st.bounce.get(), cl::NDRange(round_up(st.surfaces, kRoundUp)));
    std::vector<cl_float4> after = st.radiosity[next].read(impl.queue);
    const std::vector<cl_float4>& before = st.host_radiosity;
    st.current = next;
    st.project_field(impl);
    float largest = 0.0f, largest_change = 0.0f;
    for (std::size_t s = 0; s < st.surfaces; ++s) {
      for (int c = 0; c < 3; ++c) {
        largest = std::max(largest, after[s].s[c]);
        largest_change = std::max(largest_change, std::fabs(after[s].s[c] - before[s].s[c]));
      }
    }
    change = largest > 0.0f ? largest_change / largest : 0.0f;
    st.host_radiosity = std::move(after);
    impl.queue.finish();
  });
  ++st.bounces;
  st.last_seconds = seconds_since(started);
  return change;
}

ConvergenceReport GatherVolume::settle(float tolerance, int max_bounces) {
  ConvergenceReport report;
  while (report.updates < max_bounces) {
    report.last_change = bounce();
    ++report.updates;
    if (report.last_change < tolerance) {
      report.converged = true;
      break;
    }
  }
  return report;
}

void GatherVolume::set_lights(const std::vector<Light>& lights) {
  State& st = *state_;
  const auto started = std::chrono::steady_clock::now();
  Device::Impl& impl = st.device.impl();
  const std::size_t chunk = static_cast<std::size_t>(st.lights_per_chunk);
  const std::size_t chunks = (lights.size() + chunk - 1) / chunk;
  const std::size_t open = st.open_cells.size();
  if (lights.size() > std::numeric_limits<cl_uint>::max() / 5 || chunks * open * 3 > std::numeric_limits<cl_uint>::max()) {
    throw UsageError("gather volume: " + std::to_string(lights.size()) + " lights on " + std::to_string(open) +
                     " open cells are too many for one launch");
  }
  const std::vector<cl_float4> packed = direct::pack_lights(st.grid, lights, DirectLightOptions{});
  const std::uint64_t partial_bytes = static_cast<std::uint64_t>(chunks * open * 3) * sizeof(cl_float4);
  impl.check_allocation("gather volume: the partial sums of " + std::to_string(chunks) + " chunks of lights",
                        partial_bytes, partial_bytes);
  with_device_errors("the lights' gather field", [&] {
    st.clear_field(impl.queue);
    if (!lights.empty() && open > 0) {
      DeviceBuffer<cl_float4> light_buffer(impl, packed.size(), CL_MEM_READ_ONLY);
      light_buffer.write(impl.queue, packed);
      DeviceBuffer<cl_float4> partial(impl, chunks * open * 3);
      st.light_field.bind(st.open_packed.get(), static_cast<cl_uint>(open), light_buffer.get(),
                          static_cast<cl_uint>(lights.size()), st.occluders.get(), st.planes.get(), st.grid.dims.x,
                          st.grid.dims.y, st.grid.dims.z, partial.get());
      impl.enqueue(st.light_field.get(), cl::NDRange(round_up(open, kRoundUp), chunks));
      st.sum_lights.bind(partial.get(), st.open_buffer.get(), static_cast<cl_uint>(open), static_cast<cl_uint>(chunks),
                         static_cast<cl_uint>(st.cells), st.field());
      impl.enqueue(st.sum_lights.get(), cl::NDRange(round_up(open, kRoundUp)));
    }
    impl.queue.finish();
  });
  st.last_seconds = seconds_since(started);
}

std::vector<float> GatherVolume::download_planes() const {
  const State& st = *state_;
  Device::Impl& impl = st.device.impl();
  std::vector<float> planes;
  with_device_errors("reading the gather field", [&] {
    if (st.options.storage == Storage::Half) {
      const std::vector<cl_ushort> h = st.field_half.read(impl.queue);
      planes.resize(h.size());
      for (std::size_t i = 0; i < h.size(); ++i) planes[i] = half_bits_to_float(h[i]);
    } else {
      planes = st.field_float.read(impl.queue);
    }
  });
  return planes;
}

std::vector<float> GatherVolume::download_field() const {
  const State& st = *state_;
  const std::vector<float> planes = download_planes();
  // 3 planes of float4 per cell -> per cell 12 values.
  std::vector<float> out(st.cells * kGatherCoefficients);
  for (std::size_t c = 0; c < st.cells; ++c) {
    for (int ch = 0; ch < 3; ++ch) {
      for (int q = 0; q < 4; ++q) {
        out[c * kGatherCoefficients + 4 * ch + q] = planes[(static_cast<std::size_t>(ch) * st.cells + c) * 4 + q];
      }
    }
  }
  return out;
}

std::vector<float> GatherVolume::download_mean_irradiance() const {
  const std::vector<float> field = download_field();
  std::vector<float> out(state_->cells * 3);
  for (std::size_t c = 0; c < state_->cells; ++c) {
    for (int ch = 0; ch < 3; ++ch) out[3 * c + ch] = field[c * kGatherCoefficients + 4 * ch];
  }
  return out;
}

namespace {
std::vector<glm::vec3> vec3s(const std::vector<cl_float4>& v) {
  std::vector<glm::vec3> out(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) out[i] = glm::vec3(v[i].s[0], v[i].s[1], v[i].s[2]);
  return out;
}
}  // namespace

std::vector<glm::vec3> GatherVolume::radiosity() const {
  const State& st = *state_;
  return vec3s(st.host_radiosity);
}

std::vector<glm::vec3> GatherVolume::incident() const {
  const State& st = *state_;
  return with_device_errors("reading the incident light", [&] { return vec3s(st.incident_buffer.read(st.device.impl().queue)); });
}

std::vector<glm::vec3> GatherVolume::lookup(const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                            float offset_cells) const {
  const State& st = *state_;
  if (normals.size() != points.size()) {
    throw UsageError("gather lookup: " + std::to_string(points.size()) + " points but " +
                     std::to_string(normals.size()) + " normals");
  }
  if (points.empty()) return {};
  if (points.size() > std::numeric_limits<cl_uint>::max()) throw UsageError("gather lookup: too many points");
  std::vector<cl_float4> p(points.size()), n(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    p[i] = float4_of(st.grid.world_to_grid(points[i]));
    n[i] = float4_of(normals[i]);
  }
  Device::Impl& impl = st.device.impl();
  const std::vector<cl_float4> out = with_device_errors("the gather lookup", [&] {
    DeviceBuffer<cl_float4> pb(impl, p.size(), CL_MEM_READ_ONLY), nb(impl, n.size(), CL_MEM_READ_ONLY),
        ob(impl, p.size(), CL_MEM_WRITE_ONLY);
    pb.write(impl.queue, p);
    nb.write(impl.queue, n);
    TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl_int, cl_int, cl_int, cl::Buffer, cl::Buffer, cl_float, cl_uint,
                cl::Buffer>
        kernel = st.lookup;
    kernel.bind(st.field(), static_cast<cl_uint>(st.cells), st.solid_buffer.get(), st.grid.dims.x, st.grid.dims.y,
                st.grid.dims.z, pb.get(), nb.get(), offset_cells, static_cast<cl_uint>(p.size()), ob.get());
    impl.enqueue(kernel.get(), cl::NDRange(round_up(p.size(), kRoundUp)));
    return ob.read(impl.queue);
  });
  return vec3s(out);
}

const GatherRays& GatherVolume::rays() const { return state_->rays; }
const GatherOptions& GatherVolume::options() const { return state_->options; }
const GridSpec& GatherVolume::grid() const { return state_->grid; }
const std::vector<std::uint8_t>& GatherVolume::solid() const { return state_->solid; }
double GatherVolume::trace_seconds() const { return state_->trace_seconds; }
double GatherVolume::last_seconds() const { return state_->last_seconds; }
int GatherVolume::bounces_run() const { return state_->bounces; }
std::size_t GatherVolume::probe_count() const { return state_->rays.probe_cells.size(); }
std::size_t GatherVolume::surface_count() const { return state_->surfaces; }

std::uint64_t GatherVolume::device_bytes() const {
  const State& st = *state_;
  return st.surface_hits.bytes() + st.probe_hits.bytes() + st.occluders.bytes() + st.planes.bytes() +
         st.probe_cells.bytes() + st.fill_cells.bytes() + st.probe_of.bytes() + st.open_buffer.bytes() +
         st.open_packed.bytes() + st.solid_buffer.bytes() + st.direct_buffer.bytes() + st.albedo_buffer.bytes() +
         st.incident_buffer.bytes() + st.radiosity[0].bytes() + st.radiosity[1].bytes() + st.field_float.bytes() +
         st.field_half.bytes();
}

std::string GatherVolume::description() const {
  const State& st = *state_;
  std::ostringstream s;
  s << "directional: " << st.options.surface_rays << " rays per surface cell, " << st.rays.probe_cells.size()
    << " probes of " << st.options.probe_rays << " rays, " << st.rays.fill_cells.size()
    << " cells interpolated (lattice stride " << st.options.lattice_stride << "), " << to_string(st.options.storage)
    << " field";
  return s.str();
}

}  // namespace irvol
