// The direct light at surface cells on an OpenCL device (kernels/direct.cl): the same computation as
// reference_direct_light (host/src/reference/direct_light_reference.cpp), float for float.
//
// Work is a 2D range (surface cell, chunk of lights): llvmpipe ends a work-item's loops after 65535 iterations
// in all (docs/devices.md), so no work-item marches more than one chunk's rays; a second kernel sums the chunks
// in order, as the reference does.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "cl/device_impl.hpp"
#include "cl/launch.hpp"
#include "cl/typed_kernel.hpp"
#include "irvol/error.hpp"
#include "irvol/surfaces.hpp"
#include "surfaces/direct_light_device.hpp"
#include "surfaces/direct_light_impl.hpp"

namespace irvol {
namespace {

/// The first dimension of the launches is rounded up to this (PoCL has no non-uniform work-groups); the
/// kernels guard.
constexpr std::size_t kRoundUp = 64;

using direct::float4_of;

}  // namespace

namespace direct {

std::string build_options(Device::Impl& impl, int lights_per_chunk, bool sub_cell_occluders) {
  char margin[64];
  std::snprintf(margin, sizeof margin, "%af", static_cast<double>(direct::kPlaneMargin));
  std::string options = "-DLIGHTS_PER_CHUNK=" + std::to_string(lights_per_chunk) +
                        " -DLIGHT_SPOT=" + std::to_string(static_cast<int>(LightType::Spot)) +
                        " -DLIGHT_DIRECTIONAL=" + std::to_string(static_cast<int>(LightType::Directional)) +
                        " -DLIGHT_EMITTER=" + std::to_string(static_cast<int>(LightType::Emitter)) +
                        " -DOPEN_CELL=" + std::to_string(direct::kOpenCell) + " -DPLANE_MARGIN=" + margin +
                        " -DSUB_CELL_OCCLUDERS=" + (sub_cell_occluders ? "1" : "0");
  const cl_device_fp_config fp = impl.device.getInfo<CL_DEVICE_SINGLE_FP_CONFIG>();
  if ((fp & CL_FP_CORRECTLY_ROUNDED_DIVIDE_SQRT) != 0) options += " -cl-fp32-correctly-rounded-divide-sqrt";
  return options;
}

}  // namespace direct

struct DirectLight::State {
  Device device;
  GridSpec grid;
  DirectLightOptions options;
  std::size_t cell_count = 0;
  int lights_per_chunk = 1;
  std::vector<cl_float4> packed;  // 3 per surface cell, as `cells` holds them
  DeviceBuffer<cl_float4> cells;
  DeviceBuffer<cl_int> occluders;  // direct::occluder_map
  DeviceBuffer<cl_float4> planes;  // 2 per surface cell: (unit normal, 0), (grid-space point, 0)
  // The arguments of kernels/direct.cl's kernels, in order.
  TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl::Buffer, cl_int, cl_int, cl_int, cl::Buffer>
      direct;
  TypedKernel<cl::Buffer, cl_uint, cl_uint, cl::Buffer> sum;
  double last_seconds = 0.0;

  explicit State(Device d) : device(std::move(d)) {}
};

DirectLight::DirectLight(Device device, const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                         const SurfaceCells& surfaces, const DirectLightOptions& options)
    : state_(std::make_unique<State>(std::move(device))) {
  State& st = *state_;
  if (solid.size() != grid.cell_count()) {
    throw UsageError("direct light: the solid mask has " + std::to_string(solid.size()) + " cells, the grid " +
                     std::to_string(grid.cell_count()));
  }
  const std::size_t n = surfaces.size();
  if (surfaces.position.size() != n || surfaces.normal.size() != n || surfaces.double_sided.size() != n) {
    throw UsageError("direct light: the surface cells' arrays differ in length");
  }
  if (n > std::numeric_limits<cl_uint>::max() / 3) {
    throw UsageError("direct light: " + std::to_string(n) + " surface cells are too many for one launch");
  }
  st.grid = grid;
  st.options = options;
  st.cell_count = n;
  st.lights_per_chunk = direct::lights_per_chunk(grid.dims);

  std::vector<cl_float4> packed;
  packed.reserve(3 * n);
  for (std::size_t s = 0; s < n; ++s) {
    packed.push_back(float4_of(surfaces.position[s], surfaces.double_sided[s] != 0 ? 1.0f : 0.0f));
    packed.push_back(float4_of(surfaces.normal[s], 0.0f));
    packed.push_back(float4_of(direct::ray_start(grid, solid, surfaces, s, options), 0.0f));
  }
  const std::vector<cl_float4> planes = direct::occluder_planes(grid, surfaces);
  const std::vector<std::int32_t> occluders = direct::occluder_map(grid, solid, surfaces);
  Device::Impl& impl = st.device.impl();
  const std::uint64_t cell_bytes = static_cast<std::uint64_t>(packed.size()) * sizeof(cl_float4);
  const std::uint64_t plane_bytes = static_cast<std::uint64_t>(planes.size()) * sizeof(cl_float4);
  const std::uint64_t occluder_bytes = static_cast<std::uint64_t>(occluders.size()) * sizeof(cl_int);
  const std::uint64_t total = cell_bytes + plane_bytes + occluder_bytes;
  impl.check_allocation("direct light: the " + std::to_string(n) + " surface cells", cell_bytes, total);
  impl.check_allocation("direct light: the surface cells' planes", plane_bytes, total);
  impl.check_allocation("direct light: the occluder map", occluder_bytes, total);
  with_device_errors("uploading the surface cells for direct light", [&] {
    st.cells = DeviceBuffer<cl_float4>(impl, packed.size(), CL_MEM_READ_ONLY);
    st.planes = DeviceBuffer<cl_float4>(impl, planes.size(), CL_MEM_READ_ONLY);
    st.occluders = DeviceBuffer<cl_int>(impl, occluders.size(), CL_MEM_READ_ONLY);
    st.cells.write(impl.queue, packed);
    st.packed = packed;
    st.planes.write(impl.queue, planes);
    st.occluders.write(impl.queue, occluders);
    cl::Program program =
        impl.program("direct.cl", direct::build_options(impl, st.lights_per_chunk, options.sub_cell_occluders));
    st.direct = decltype(st.direct)(program, "direct_light");
    st.sum = decltype(st.sum)(program, "sum_chunks");
  });
}

DirectLight::~DirectLight() = default;
DirectLight::DirectLight(DirectLight&&) noexcept = default;
DirectLight& DirectLight::operator=(DirectLight&&) noexcept = default;

std::vector<glm::vec3> DirectLight::compute(const std::vector<Light>& lights) { return compute_cells(lights, nullptr); }

std::vector<glm::vec3> DirectLight::compute_at(const std::vector<Light>& lights,
                                               const std::vector<std::uint32_t>& cells) {
  for (const std::uint32_t c : cells) {
    if (c >= state_->cell_count) {
      throw UsageError("direct light: surface cell " + std::to_string(c) + " of " + std::to_string(state_->cell_count));
    }
  }
  return compute_cells(lights, &cells);
}

bool DirectLight::same_cell(std::size_t s, const DirectLight& other, std::size_t t) const {
  const State& a = *state_;
  const State& b = *other.state_;
  if (s >= a.cell_count || t >= b.cell_count) return false;
  for (std::size_t q = 0; q < 3; ++q) {
    const cl_float4& x = a.packed[3 * s + q];
    const cl_float4& y = b.packed[3 * t + q];
    if (x.s[0] != y.s[0] || x.s[1] != y.s[1] || x.s[2] != y.s[2] || x.s[3] != y.s[3]) return false;
  }
  return true;
}

glm::vec3 DirectLight::ray_start(std::size_t s) const {
  const cl_float4& p = state_->packed.at(3 * s + 2);
  return glm::vec3(p.s[0], p.s[1], p.s[2]);
}

std::vector<glm::vec3> DirectLight::compute_cells(const std::vector<Light>& lights,
                                                  const std::vector<std::uint32_t>* listed) {
  State& st = *state_;
  st.last_seconds = 0.0;
  const std::size_t cell_count = listed ? listed->size() : st.cell_count;
  std::vector<glm::vec3> out(cell_count, glm::vec3(0.0f));
  if (cell_count == 0 || lights.empty()) return out;
  const std::size_t chunk = static_cast<std::size_t>(st.lights_per_chunk);
  const std::size_t chunks = (lights.size() + chunk - 1) / chunk;
  if (lights.size() > std::numeric_limits<cl_uint>::max() / 5 ||
      chunks * cell_count > std::numeric_limits<cl_uint>::max()) {
    throw UsageError("direct light: " + std::to_string(lights.size()) + " lights on " + std::to_string(cell_count) +
                     " surface cells are too many for one launch");
  }
  const std::vector<cl_float4> packed = direct::pack_lights(st.grid, lights, st.options);
  Device::Impl& impl = st.device.impl();
  const std::uint64_t light_bytes = static_cast<std::uint64_t>(packed.size()) * sizeof(cl_float4);
  const std::uint64_t partial_bytes = static_cast<std::uint64_t>(chunks * cell_count) * sizeof(cl_float4);
  const std::uint64_t out_bytes = static_cast<std::uint64_t>(cell_count) * sizeof(cl_float4);
  const std::uint64_t total =
      light_bytes + partial_bytes + out_bytes + st.cells.bytes() + st.planes.bytes() + st.occluders.bytes();
  impl.check_allocation("direct light: the " + std::to_string(lights.size()) + " lights", light_bytes, total);
  impl.check_allocation("direct light: the partial sums of " + std::to_string(chunks) + " chunks of lights",
                        partial_bytes, total);
  const std::string context = "computing the direct light of " + std::to_string(lights.size()) + " lights at " +
                              std::to_string(cell_count) + " surface cells";
  const std::vector<cl_float4> result = with_device_errors(context.c_str(), [&] {
    // The kernel reads only its own cell's entries of the cells (the occluders and planes are the whole grid's), so
    // the listed cells' entries alone give the same values as the whole set.
    DeviceBuffer<cl_float4> listed_cells;
    if (listed) {
      std::vector<cl_float4> entries;
      entries.reserve(3 * listed->size());
      for (const std::uint32_t c : *listed) {
        for (std::size_t q = 0; q < 3; ++q) entries.push_back(st.packed[3 * static_cast<std::size_t>(c) + q]);
      }
      listed_cells = DeviceBuffer<cl_float4>(impl, entries.size(), CL_MEM_READ_ONLY);
      listed_cells.write(impl.queue, entries);
    }
    const DeviceBuffer<cl_float4>& cell_buffer = listed ? listed_cells : st.cells;
    DeviceBuffer<cl_float4> light_buffer(impl, packed.size(), CL_MEM_READ_ONLY);
    DeviceBuffer<cl_float4> partial(impl, chunks * cell_count);
    DeviceBuffer<cl_float4> sums(impl, cell_count, CL_MEM_WRITE_ONLY);
    light_buffer.write(impl.queue, packed);
    const cl_uint cells = static_cast<cl_uint>(cell_count);
    st.direct.bind(cell_buffer.get(), cells, light_buffer.get(), static_cast<cl_uint>(lights.size()), st.occluders.get(),
                   st.planes.get(), st.grid.dims.x, st.grid.dims.y, st.grid.dims.z, partial.get());
    st.sum.bind(partial.get(), cells, static_cast<cl_uint>(chunks), sums.get());
    cl::Event direct_event, sum_event;
    // The listed cells' count changes with every change of geometry: a fixed work-group size then, as PoCL compiles
    // a kernel per work-group size it chooses.
    const cl::NDRange local2 = listed ? cl::NDRange(kRoundUp, 1) : cl::NullRange;
    const cl::NDRange local1 = listed ? cl::NDRange(kRoundUp) : cl::NullRange;
    impl.enqueue(st.direct.get(), cl::NDRange(round_up(cell_count, kRoundUp), chunks), local2, &direct_event);
    impl.enqueue(st.sum.get(), cl::NDRange(round_up(cell_count, kRoundUp)), local1, &sum_event);
    std::vector<cl_float4> values = sums.read(impl.queue);
    st.last_seconds = event_seconds(direct_event) + event_seconds(sum_event);
    return values;
  });
  for (std::size_t c = 0; c < cell_count; ++c) out[c] = glm::vec3(result[c].s[0], result[c].s[1], result[c].s[2]);
  return out;
}

double DirectLight::last_kernel_seconds() const { return state_->last_seconds; }

}  // namespace irvol
