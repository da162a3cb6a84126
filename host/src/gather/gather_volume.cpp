// The gather volume on an OpenCL device (kernels/gather.cl): the computations of its references
// (host/src/reference/gather_reference.cpp), float for float where division is correctly rounded (the host asks for
// -cl-fp32-correctly-rounded-divide-sqrt where the device offers it).
//
// Every launch is one work-item per ray (the tables) or per cell, so no work-item loops more than 4096 rays or one
// march: llvmpipe ends a work-item's loops after 65535 iterations (docs/devices.md).
#include <algorithm>
#include <array>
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
#include "surfaces/clearance.hpp"
#include "surfaces/direct_light_device.hpp"
#include "surfaces/direct_light_impl.hpp"
#include "surfaces/march.hpp"
#include "surfaces/ray_frame.hpp"

namespace irvol {
namespace {

/// Launches' first dimension is rounded up to this (kernels guard), and the launches whose size changes from one
/// change of geometry to the next (the rays listed to trace again) take it as their work-group size, so that PoCL,
/// which compiles a kernel per work-group size, compiles them once.
constexpr std::size_t kRoundUp = 64;

/// first_hit's planes per surface slot (kernels/march.clh's blocks_first_hit): (plane a's unit normal,
/// SurfaceCells::occluder_planes), (its grid-space point, 1 where the cell holds two sides), (plane b's unit normal,
/// 0), (its point, 0); plane a is the cell's own, or an edge's first face's, plane b an edge's second face's.
constexpr std::size_t kPlanesPerSlot = 4;
using direct::float4_of;

/// kernels/gather.cl's options: march.clh's defines (surface cells block the rays by their planes, as they block
/// the lights' field's) and the field's storage as StorageFormat defines it: its kernel variant
/// (StorageFormat::device_defines()) and, for half storage, FIELD_MAX, the largest value it keeps
/// (StorageFormat::largest_value, as a hexadecimal literal: exactly the host's float).
std::string build_options(Device::Impl& impl, const StorageFormat& format) {
  char margin[64];
  std::snprintf(margin, sizeof margin, "%af", static_cast<double>(direct::kPlaneMargin));
  std::string options = "-DOPEN_CELL=" + std::to_string(direct::kOpenCell) + " -DPLANE_MARGIN=" + margin +
                        " -DSUB_CELL_OCCLUDERS=1" + " -DHIT_PLANES=" + std::to_string(kPlanesPerSlot);
  char field_weight[64];
  std::snprintf(field_weight, sizeof field_weight, "%af", static_cast<double>(kSurfaceRecordFieldWeight));
  options +=
      " -DRECORD_FACING_POWER=" + std::to_string(kSurfaceRecordFacingPower) + " -DRECORD_FIELD_WEIGHT=" + field_weight;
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

/// Directions in buckets, for the mark kernels: per bucket two float4, (unit axis, cos of its half-angle) and (first,
/// count into `order`, sin of the half-angle, 0); `order` the direction numbers bucket by bucket.
struct DirectionBuckets {
  std::vector<cl_float4> cones;
  std::vector<cl_int> order;
};

/// Groups unit directions by the cube face they point to (the axis of their largest component) and the quadrant of
/// the face's 2 x 2 squares: 24 buckets at most, each with the cone around the normalized mean that holds its
/// directions (its half-angle widened by 1e-3 radians for rounding).
DirectionBuckets direction_buckets(const std::vector<glm::vec3>& dirs) {
  std::vector<std::vector<int>> groups(24);
  for (std::size_t r = 0; r < dirs.size(); ++r) {
    const glm::vec3& d = dirs[r];
    int axis = 0;
    for (int a = 1; a < 3; ++a) {
      if (std::fabs(d[a]) > std::fabs(d[axis])) axis = a;
    }
    const int face = 2 * axis + (d[axis] < 0.0f ? 1 : 0);
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    const int quadrant = (d[u] < 0.0f ? 0 : 1) + (d[v] < 0.0f ? 0 : 2);
    groups[static_cast<std::size_t>(4 * face + quadrant)].push_back(static_cast<int>(r));
  }
  DirectionBuckets out;
  for (const std::vector<int>& group : groups) {
    if (group.empty()) continue;
    glm::dvec3 mean(0.0);
    for (const int r : group) mean += glm::dvec3(dirs[static_cast<std::size_t>(r)]);
    const glm::dvec3 axis = glm::length(mean) > 0.0 ? glm::normalize(mean) : glm::dvec3(0.0, 0.0, 1.0);
    double half = 0.0;
    for (const int r : group) {
      const double c =
          std::clamp(glm::dot(axis, glm::normalize(glm::dvec3(dirs[static_cast<std::size_t>(r)]))), -1.0, 1.0);
      half = std::max(half, std::acos(c));
    }
    half = std::min(half + 1e-3, 3.14159265358979323846);
    const auto first = static_cast<float>(out.order.size());
    out.order.insert(out.order.end(), group.begin(), group.end());
    out.cones.push_back(float4_of(glm::vec3(axis), static_cast<float>(std::cos(half))));
    out.cones.push_back(cl_float4{{first, static_cast<float>(group.size()), static_cast<float>(std::sin(half)), 0.0f}});
  }
  return out;
}

/// The most changed boxes the mark kernels test ray by ray (kernels/gather.cl's MAX_MARK_BOXES).
constexpr std::size_t kMaxMarkBoxes = 8;

/// A changed box's margin in the mark kernels' ray test, in cells: far above the march's rounding (a few ulps of
/// the grid's size), so that a ray the test lets pass never marches through a changed cell.
constexpr float kMarkMargin = 1.0f / 64.0f;

/// A surface cell's ray frame reads the solid cells within this many cells of its cell (surfaces::ray_frame: the
/// start moves up to three cells along the normal from a position inside the cell, a cell to spare).
constexpr int kFrameReach = 5;

/// The slot table is found again after a change in boxes of bricks of this many cells.
constexpr int kTableBrick = 8;

/// Whether surface cells a[s] and b[t] block the gather's rays by the same planes.
static bool same_occluder_planes(const SurfaceCells& a, std::size_t s, const SurfaceCells& b, std::size_t t) {
  return a.occluder_planes[s] == b.occluder_planes[t] && a.edge_normal[2 * s] == b.edge_normal[2 * t] &&
         a.edge_normal[2 * s + 1] == b.edge_normal[2 * t + 1] && a.edge_position[2 * s] == b.edge_position[2 * t] &&
         a.edge_position[2 * s + 1] == b.edge_position[2 * t + 1];
}

/// Whether surface cells a[s] and b[t] leave their cells the same way (direct::shadow_plane: at an edge, both faces'
/// mean normal gives the ray start's direction).
static bool same_shadow_plane(const GridSpec& grid, const SurfaceCells& a, std::size_t s, const SurfaceCells& b,
                              std::size_t t) {
  const direct::ShadowPlane x = direct::shadow_plane(grid, a, s);
  const direct::ShadowPlane y = direct::shadow_plane(grid, b, t);
  return x.normal == y.normal && x.point == y.point;
}

struct GatherVolume::State {
  Device device;
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  GatherOptions options;
  GatherRays rays;  // sizes, probe and fill cells; the hit tables only once downloaded
  bool hits_downloaded = false;
  gather::ProbeLayout layout;  // canonical: probe p is the p-th probe cell in ascending order
  std::size_t surfaces = 0;    // surface cells (canonical indices 0 .. surfaces - 1)
  std::size_t cells = 0;
  int lights_per_chunk = 1;
  GatherUpdate last_update;

  // Slots: the device arrays hold each surface cell and probe in a slot that keeps its place while the geometry
  // changes, so that a ray the change cannot reach keeps its table entry untouched.
  std::size_t surface_capacity = 0, probe_capacity = 0;
  std::vector<std::int32_t> surface_slot;   // canonical surface cell -> slot
  std::vector<std::int32_t> slot_surface;   // slot -> canonical surface cell, -1 when free
  std::vector<std::int32_t> probe_slot;     // canonical probe -> slot
  std::vector<std::int32_t> slot_cell;      // probe slot -> its cell, -1 when free
  std::vector<cl_float4> frames;            // 4 per surface slot (kernels/gather.cl's frames)
  std::vector<cl_float4> albedo4;           // per surface slot
  std::vector<cl_uchar> active;             // per surface slot
  std::vector<cl_int> slot_at;              // the slot table as uploaded (surface_at)
  std::vector<cl_int> slot_probe_at;        // per cell its probe's slot, -1 for none, as uploaded (probe_of)
  std::vector<std::uint8_t> entry_changed;  // update_slot_table's per-cell flags, kept to spare a grid-sized allocation
  std::vector<cl_float4> slot_normals;      // per surface slot, as uploaded
  std::vector<cl_int> slot_occluder_at;     // the march's occluder map on slots, as uploaded (march_occluders)
  std::vector<cl_float4> slot_planes;       // kPlanesPerSlot per surface slot (kernels/march.clh's blocks_first_hit)
  SurfaceCells surface_cells;               // canonical, for the lights' field's occluders (made when first needed)

  DeviceBuffer<cl_int> occluders;
  ClearanceField clearance;         // empty-space skipping: the solid mask's clearance field (a byte per cell)
  DeviceBuffer<cl_int> surface_at;  // per cell, the slots of its surface cells (int2)
  DeviceBuffer<cl_float4> frame_buffer, normal_buffer, local_dirs;
  DeviceBuffer<cl_uchar> active_buffer;
  DeviceBuffer<cl_float4> planes;
  // The rays' march: the occluder map with slots for surface cells (per cell), and the planes per surface slot.
  DeviceBuffer<cl_int> march_occluders;
  DeviceBuffer<cl_float4> march_planes;
  DeviceBuffer<cl_float4> sphere_dirs;
  DeviceBuffer<cl_int> surface_hit_cells, probe_hit_cells;  // per slot and ray, the cell it meets first (-1: none)
  DeviceBuffer<cl_int> surface_hits, probe_hits;            // per slot and ray, the surface slot it takes (-1: none)
  DeviceBuffer<cl_int> probe_cells, fill_cells, probe_of;   // probe_cells per probe slot (-1: free)
  // The open cells, for the lights' field: made when it is first needed after a change of geometry.
  bool open_valid = false;
  std::size_t open_count = 0;
  DeviceBuffer<cl_int> open_buffer;
  DeviceBuffer<cl_float4> open_packed;  // 3 per open cell: (world centre, 0), 0, (grid centre, 0)
  DeviceBuffer<cl_uchar> solid_buffer;
  DeviceBuffer<cl_float4> direct_buffer, albedo_buffer, incident_buffer, radiosity[2];  // per surface slot
  DeviceBuffer<cl_float> field_float;  // 12 per cell, as 3 planes of float4
  DeviceBuffer<cl_ushort> field_half;  // the same as halves
  int current = 0;                     // radiosity[current] holds the radiosity
  // The field is not yet projected from radiosity[current] (set_direct leaves it to the next bounce or read, which
  // projects it: a frame's set_direct is followed by a bounce that projects again).
  bool field_stale = false;
  std::vector<cl_float4> host_radiosity;  // a copy of radiosity[current] (per slot), to measure a bounce's change
  int bounces = 0;
  double trace_seconds = 0.0;
  double last_seconds = 0.0;

  TypedKernel<cl::Buffer, cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer,
              cl_int, cl_int, cl_int, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer>
      trace_surface;
  TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer, cl_int, cl_int,
              cl_int, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer>
      trace_probe;
  TypedKernel<cl::Buffer, cl_uint, cl::Buffer, cl::Buffer, cl_uint, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer,
              cl_int, cl_int, cl_int, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer>
      retrace_surface, retrace_probe;
  TypedKernel<cl::Buffer, cl::Buffer, cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer,
              cl::Buffer, cl::Buffer, cl_uint, cl_float, cl_int, cl_int, cl::Buffer, cl_uint, cl::Buffer>
      mark_surface;
  TypedKernel<cl::Buffer, cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl_uint, cl::Buffer, cl::Buffer,
              cl::Buffer, cl_uint, cl_float, cl_int, cl_int, cl::Buffer, cl_uint, cl::Buffer>
      mark_probe;
  TypedKernel<cl::Buffer, cl::Buffer, cl_uint, cl::Buffer, cl::Buffer, cl::Buffer> records;
  // The rays the mark kernels list (at most its size: beyond it every ray is traced), and their count.
  DeviceBuffer<cl_uint> listed, listed_count;
  // The rays' directions in buckets with bounding cones, for the mark kernels (direction_buckets).
  DeviceBuffer<cl_float4> surface_buckets, probe_buckets;
  DeviceBuffer<cl_int> surface_order, probe_order;
  cl_uint surface_bucket_count = 0, probe_bucket_count = 0;
  TypedKernel<cl::Buffer, cl_uint, cl_float, cl_uint, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer, cl::Buffer,
              cl::Buffer>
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

  const cl::Buffer& field() const { return options.storage == Storage::Half ? field_half.get() : field_float.get(); }
  void clear_field(cl::CommandQueue& q) {
    if (options.storage == Storage::Half) {
      field_half.fill(q, cl_ushort(0));
    } else {
      field_float.fill(q, 0.0f);
    }
  }
  /// clear_field in the cells of box b (the field's three planes).
  void clear_field_in(cl::CommandQueue& q, const CellBox& b) {
    const std::array<std::size_t, 3> size = extent_of(b.hi - b.lo + glm::ivec3(1));
    for (std::size_t plane = 0; plane < 3; ++plane) {
      std::array<std::size_t, 3> lo = extent_of(b.lo);
      lo[2] += plane * static_cast<std::size_t>(grid.dims.z);  // plane p follows p whole grids of float4
      const std::array<std::size_t, 3> three_grids = {grid_extent()[0], grid_extent()[1], 3 * grid_extent()[2]};
      if (options.storage == Storage::Half) {
        field_half.fill_box(q, cl_ushort(0), three_grids, 4, lo, size);
      } else {
        field_float.fill_box(q, 0.0f, three_grids, 4, lo, size);
      }
    }
  }
  std::size_t probe_count() const { return layout.probe_cells.size(); }
  std::size_t sr() const { return static_cast<std::size_t>(options.surface_rays); }
  std::size_t pr() const { return static_cast<std::size_t>(options.probe_rays); }
  std::size_t surface_ray_count() const { return surfaces * sr(); }
  std::size_t probe_ray_count() const { return probe_count() * pr(); }

  void project_field(Device::Impl& impl) {
    const cl_uint slots = static_cast<cl_uint>(probe_capacity);
    const float inv = 1.0f / static_cast<float>(options.probe_rays);
    const float two_inv = 2.0f / static_cast<float>(options.probe_rays);
    project.bind(probe_cells.get(), slots, probe_hits.get(), static_cast<cl_uint>(options.probe_rays),
                 sphere_dirs.get(), inv, two_inv, radiosity[current].get(), static_cast<cl_uint>(cells), field());
    if (slots > 0) impl.enqueue(project.get(), cl::NDRange(round_up(slots, kRoundUp)));
    const cl_uint fills = static_cast<cl_uint>(layout.fill_cells.size());
    fill.bind(fill_cells.get(), fills, probe_of.get(), options.lattice_stride, grid.dims.x, grid.dims.y, grid.dims.z,
              static_cast<cl_uint>(cells), field());
    if (fills > 0) impl.enqueue(fill.get(), cl::NDRange(round_up(fills, kRoundUp)));
    records.bind(surface_at.get(), solid_buffer.get(), static_cast<cl_uint>(cells), normal_buffer.get(),
                 incident_buffer.get(), field());
    impl.enqueue(records.get(), cl::NDRange(round_up(cells, kRoundUp)));
  }

  /// Projects the field from the radiosity where set_direct() left that to be done.
  void ensure_field(Device::Impl& impl) {
    if (!field_stale) return;
    project_field(impl);
    impl.queue.finish();
    field_stale = false;
  }

  /// The march's clearance field, or the solid mask where the march goes cell by cell (the kernels ignore it).
  const cl::Buffer& clearance_buffer() const {
    return options.empty_space_skipping ? clearance.buffer() : solid_buffer.get();
  }

  void build_kernels(Device::Impl& impl) {
    const StorageFormat format = StorageFormat::of(options.storage);
    std::string gather_options = build_options(impl, format);
    if (options.empty_space_skipping) gather_options += " " + clearance_build_options();
    cl::Program program = impl.program("gather.cl", gather_options);
    cl::Program field_program =
        impl.program("direct.cl", direct::build_options(impl, lights_per_chunk, true) + " -DLIGHT_FIELD");
    trace_surface = decltype(trace_surface)(program, "trace_surface_rays");
    trace_probe = decltype(trace_probe)(program, "trace_probe_rays");
    retrace_surface = decltype(retrace_surface)(program, "retrace_surface_rays");
    retrace_probe = decltype(retrace_probe)(program, "retrace_probe_rays");
    mark_surface = decltype(mark_surface)(program, "mark_surface_rays");
    mark_probe = decltype(mark_probe)(program, "mark_probe_rays");
    bounce = decltype(bounce)(program, "bounce");
    project = decltype(project)(program, "project_probes");
    fill = decltype(fill)(program, "fill_cells");
    light_field = decltype(light_field)(field_program, "direct_light");
    sum_lights = decltype(sum_lights)(program, "sum_light_chunks");
    lookup = decltype(lookup)(program, "directional_lookup");
    records = decltype(records)(program, "surface_records");
  }

  /// What set_geometry() leaves for the rays: per surface slot and per probe slot, whether every ray of it must be
  /// traced (a new surface cell or probe, or one whose rays start or turn differently).
  struct SlotChanges {
    std::vector<cl_uchar> surface_retrace;
    std::vector<cl_uchar> probe_retrace;
    /// The cells whose surface cells a ray takes changed (other slots, or slots whose normal changed), as a box per
    /// brick of 8 cells around them: a ray whose march reaches one must take its surface cell again.
    std::vector<CellBox> taken_changed;
  };

  /// Gives every item without a slot (slot_of[item] < 0) the lowest free slot (owner[slot] < 0), past the end when
  /// none is free, and sets owner[slot] = owned(item). Returns, per slot, 1 where an item took it here.
  template <class Owned>
  static std::vector<cl_uchar> take_free_slots(std::vector<std::int32_t>& slot_of, std::vector<std::int32_t>& owner,
                                               Owned&& owned) {
    std::vector<cl_uchar> taken(owner.size(), 0);
    std::size_t next_free = 0;
    for (std::size_t item = 0; item < slot_of.size(); ++item) {
      if (slot_of[item] >= 0) continue;
      while (next_free < owner.size() && owner[next_free] >= 0) ++next_free;
      if (next_free == owner.size()) {
        owner.push_back(-1);
        taken.push_back(0);
      }
      slot_of[item] = static_cast<std::int32_t>(next_free);
      owner[next_free] = owned(item);
      taken[next_free] = 1;
    }
    return taken;
  }

  /// Grows a per-slot device buffer to `count` elements, keeping the first `kept` (the slots in use before).
  template <class T>
  static void grow(Device::Impl& impl, DeviceBuffer<T>& buffer, std::size_t count, std::size_t kept) {
    if (buffer.size() == count) return;
    DeviceBuffer<T> grown(impl, count);
    const std::size_t copied = std::min({kept, buffer.size(), count});
    if (copied > 0) impl.queue.enqueueCopyBuffer(buffer.get(), grown.get(), 0, 0, copied * sizeof(T));
    buffer = std::move(grown);
  }

  /// Takes the solid mask and the surface cells: the host's tables (the probe layout: with `changed`, only its
  /// cells within a cell of the boxes found again), the slots (with `previous`, each surface cell and probe that
  /// stays keeps its slot; new ones take free slots, or new ones past the end), and every buffer. First time
  /// (`previous` null): slot = canonical index, and the light starts at 0; after a change the light of the slots
  /// that stay is kept and the new and freed slots start at 0.
  SlotChanges set_geometry(Device::Impl& impl, const std::vector<std::uint8_t>& new_solid, const SurfaceCells& given,
                           const std::vector<CellBox>* changed, const std::vector<std::int32_t>* previous) {
    march::check_solid(grid, new_solid, "gather volume");
    march::check_surfaces(given, "gather volume");
    const std::size_t n = given.size();
    // After a change the slot table is found again only where it can have changed (update_slot_table); the first
    // time over the whole grid.
    const std::vector<std::int32_t> surface_table =
        previous ? std::vector<std::int32_t>{} : gather::surface_at_table(grid, new_solid, given);
    gather::ProbeLayout new_layout = changed
                                         ? gather::updated_probe_layout(grid, new_solid, options.lattice_stride, layout,
                                                                        grown_and_merged(*changed, 1, grid.dims))
                                         : gather::probe_layout(grid, new_solid, options.lattice_stride);

    // Surface slots.
    SlotChanges out;
    std::vector<std::int32_t> new_surface_slot(n, -1);
    std::vector<cl_float4> new_frames(4 * n);
    // A frame depends on its surface cell's position and normal and on the solid cells within kFrameReach of its cell
    // (the ray start moves up to three cells along the normal): one that stays the same there keeps its frame.
    // It also depends on whether a surface cell within a cell of it blocks whole (the start's offset,
    // surfaces::gather_ray_frame): the cells of surface cells that are new, gone or block otherwise now, grown by one.
    std::vector<CellBox> frame_region;
    if (previous) {
      frame_region = grown_and_merged(*changed, kFrameReach, grid.dims);
      std::vector<std::int32_t> blocking_changed;
      std::vector<std::uint8_t> kept(surface_cells.size(), 0);
      for (std::size_t c = 0; c < n; ++c) {
        const std::int32_t p = (*previous)[c];
        if (p < 0 || static_cast<std::size_t>(p) >= surface_cells.size()) {
          blocking_changed.push_back(given.cells[c]);
          continue;
        }
        kept[static_cast<std::size_t>(p)] = 1;
        if (surface_cells.occluder_planes[static_cast<std::size_t>(p)] != given.occluder_planes[c]) {
          blocking_changed.push_back(given.cells[c]);
        }
      }
      for (std::size_t p = 0; p < surface_cells.size(); ++p) {
        if (kept[p] == 0) blocking_changed.push_back(surface_cells.cells[p]);
      }
      const std::vector<CellBox> around = brick_region(blocking_changed, {}, 1);
      frame_region.insert(frame_region.end(), around.begin(), around.end());
    }
    march::parallel_ranges(n, [&](std::size_t first, std::size_t last) {
      for (std::size_t c = first; c < last; ++c) {
        const std::int32_t p = previous ? (*previous)[c] : -1;
        if (p >= 0 && static_cast<std::size_t>(p) < surface_slot.size() && surface_cells.cells[p] == given.cells[c] &&
            surface_cells.position[p] == given.position[c] && surface_cells.normal[p] == given.normal[c] &&
            same_occluder_planes(surface_cells, static_cast<std::size_t>(p), given, c) &&
            same_shadow_plane(grid, surface_cells, static_cast<std::size_t>(p), given, c)) {
          const glm::ivec3 at = coords_of(given.cells[c]);
          if (!in_boxes(frame_region, at.x, at.y, at.z)) {
            const auto slot = static_cast<std::size_t>(surface_slot[static_cast<std::size_t>(p)]);
            for (std::size_t q = 0; q < 4; ++q) new_frames[4 * c + q] = frames[4 * slot + q];
            continue;
          }
        }
        const surfaces::Frame f = surfaces::gather_ray_frame(grid, new_solid, given, c);
        new_frames[4 * c] = float4_of(f.start);
        new_frames[4 * c + 1] = float4_of(f.t1);
        new_frames[4 * c + 2] = float4_of(f.t2);
        new_frames[4 * c + 3] = float4_of(f.n);
      }
    });
    // A surface cell that stays keeps its slot (its rays traced again where they start or turn differently now); a
    // new one takes a free slot. The first time every slot is new, slot = canonical index.
    std::vector<std::int32_t> new_slot_surface(previous ? slot_surface.size() : 0, -1);
    std::vector<cl_uchar> surface_retrace(new_slot_surface.size(), 0);
    for (std::size_t c = 0; previous && c < n; ++c) {
      const std::int32_t p = (*previous)[c];
      if (p < 0 || static_cast<std::size_t>(p) >= surface_slot.size()) continue;
      const std::int32_t slot = surface_slot[static_cast<std::size_t>(p)];
      new_surface_slot[c] = slot;
      new_slot_surface[static_cast<std::size_t>(slot)] = static_cast<std::int32_t>(c);
      bool same = true;
      for (std::size_t q = 0; q < 4 && same; ++q) {
        const cl_float4& x = new_frames[4 * c + q];
        const cl_float4& y = frames[4 * static_cast<std::size_t>(slot) + q];
        same = x.s[0] == y.s[0] && x.s[1] == y.s[1] && x.s[2] == y.s[2];
      }
      if (!same) surface_retrace[static_cast<std::size_t>(slot)] = 1;
    }
    const std::vector<cl_uchar> fresh_slot =
        take_free_slots(new_surface_slot, new_slot_surface, [](std::size_t c) { return static_cast<std::int32_t>(c); });
    surface_retrace.resize(fresh_slot.size(), 0);
    for (std::size_t slot = 0; slot < fresh_slot.size(); ++slot) surface_retrace[slot] |= fresh_slot[slot];
    const std::size_t surface_slots = new_slot_surface.size();
    // A probe keeps the slot of the probe in its cell before; a new one takes a free slot.
    const std::size_t probes = new_layout.probe_cells.size();
    std::vector<std::int32_t> new_probe_slot(probes, -1);
    std::vector<std::int32_t> new_slot_cell(previous ? slot_cell.size() : 0, -1);
    for (std::size_t q = 0; previous && q < probes; ++q) {
      const std::int32_t before = layout.probe_of[static_cast<std::size_t>(new_layout.probe_cells[q])];
      if (before < 0) continue;
      const std::int32_t slot = probe_slot[static_cast<std::size_t>(before)];
      new_probe_slot[q] = slot;
      new_slot_cell[static_cast<std::size_t>(slot)] = new_layout.probe_cells[q];
    }
    std::vector<cl_uchar> probe_retrace =
        take_free_slots(new_probe_slot, new_slot_cell, [&](std::size_t q) { return new_layout.probe_cells[q]; });
    const std::size_t probe_slots = new_slot_cell.size();
    if (cells > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max()) ||
        surface_slots * sr() > std::numeric_limits<cl_uint>::max() ||
        probe_slots * pr() > std::numeric_limits<cl_uint>::max()) {
      throw UsageError("gather volume: " + std::to_string(cells) + " cells, " + std::to_string(n) +
                       " surface cells and " + std::to_string(probes) + " probes are too many for one launch");
    }

    // Per-slot host arrays.
    std::vector<cl_float4> slot_frames(4 * surface_slots, cl_float4{{0.0f, 0.0f, 0.0f, 0.0f}});
    std::vector<cl_float4> normals(surface_slots, cl_float4{{0.0f, 0.0f, 0.0f, 0.0f}});
    std::vector<cl_float4> slot_albedo(surface_slots, cl_float4{{0.0f, 0.0f, 0.0f, 0.0f}});
    std::vector<cl_uchar> slot_active(surface_slots, 0);
    std::vector<cl_float4> new_planes(kPlanesPerSlot * surface_slots, cl_float4{{0.0f, 0.0f, 0.0f, 0.0f}});
    for (std::size_t c = 0; c < n; ++c) {
      const auto slot = static_cast<std::size_t>(new_surface_slot[c]);
      for (std::size_t q = 0; q < 4; ++q) slot_frames[4 * slot + q] = new_frames[4 * c + q];
      normals[slot] = float4_of(given.normal[c]);
      const march::CellHitPlanes h = march::hit_planes_of(grid, given, c);
      cl_float4* q = &new_planes[kPlanesPerSlot * slot];
      q[0] = float4_of(h.normal_a, static_cast<float>(given.occluder_planes[c]));
      q[1] = float4_of(h.point_a, march::cell_has_two_sides(given, c) ? 1.0f : 0.0f);
      q[2] = float4_of(h.normal_b);
      q[3] = float4_of(h.point_b);
      slot_albedo[slot] = float4_of(given.albedo[c]);
      slot_active[slot] = 1;
    }
    // The table of slots: (first side's slot, second side's or -1), -1 for none.
    std::vector<CellBox> table_region;
    if (!previous) {
      slot_occluder_at = direct::occluder_map(grid, new_solid, given, true);
      for (cl_int& o : slot_occluder_at) {
        if (o >= 0) o = new_surface_slot[static_cast<std::size_t>(o)];
      }
      slot_at.assign(surface_table.size(), -1);
      for (std::size_t c = 0; c < cells; ++c) {
        const std::int32_t first = surface_table[2 * c];
        const std::int32_t count = surface_table[2 * c + 1];
        if (count >= 1 && first >= 0) slot_at[2 * c] = new_surface_slot[static_cast<std::size_t>(first)];
        if (count >= 2 && first >= 0) slot_at[2 * c + 1] = new_surface_slot[static_cast<std::size_t>(first) + 1];
      }
    } else {
      // An entry depends on the cell's own surface cells, its solidity and its neighbours' (an open face; the
      // nearest neighbour with surface cells of its own): it can change only within a cell of a changed box or of a
      // surface cell that is new, gone, moved or turned (its normal: of two sides a ray takes the one facing it;
      // its position and normal: the plane that blocks the rays in its cell).
      std::vector<std::int32_t> touched;
      for (std::size_t c = 0; c < n; ++c) {
        const std::int32_t p = (*previous)[c];
        if (p < 0 || static_cast<std::size_t>(p) >= surface_cells.size()) {
          touched.push_back(given.cells[c]);
        } else if (surface_cells.cells[p] != given.cells[c] || surface_cells.normal[p] != given.normal[c] ||
                   surface_cells.position[p] != given.position[c] ||
                   !same_occluder_planes(surface_cells, p, given, c)) {
          touched.push_back(given.cells[c]);
          touched.push_back(surface_cells.cells[p]);
        }
      }
      for (std::size_t slot = 0; slot < slot_surface.size(); ++slot) {
        const std::int32_t before = slot_surface[slot];
        if (before >= 0 && new_slot_surface[slot] < 0) touched.push_back(surface_cells.cells[before]);
      }
      table_region = brick_region(touched, *changed, 1);
      out.taken_changed = update_slot_table(new_solid, given, new_surface_slot, normals, new_planes, table_region);
    }
    // Per cell its probe's slot: after a change found again only where the probe layout was (a probe that stays keeps
    // its slot).
    const std::vector<CellBox> layout_region =
        changed ? grown_and_merged(*changed, 1, grid.dims) : std::vector<CellBox>{};
    if (!previous) {
      slot_probe_at.assign(new_layout.probe_of.size(), -1);
      for (std::size_t q = 0; q < probes; ++q) {
        slot_probe_at[static_cast<std::size_t>(new_layout.probe_cells[q])] = new_probe_slot[q];
      }
    } else {
      for (const CellBox& b : layout_region) {
        for (int k = b.lo.z; k <= b.hi.z; ++k) {
          for (int j = b.lo.y; j <= b.hi.y; ++j) {
            for (int i = b.lo.x; i <= b.hi.x; ++i) {
              const std::size_t c = grid.index(i, j, k);
              const std::int32_t probe = new_layout.probe_of[c];
              slot_probe_at[c] = probe < 0 ? -1 : new_probe_slot[static_cast<std::size_t>(probe)];
            }
          }
        }
      }
    }

    const StorageFormat format = StorageFormat::of(options.storage);
    const std::uint64_t field_bytes =
        static_cast<std::uint64_t>(cells) * kGatherCoefficients * (format.light_bytes_per_cell / 4);
    // Hit cells and surface slots per ray, and the list of rays to trace again.
    const std::uint64_t table_bytes =
        static_cast<std::uint64_t>(surface_slots * sr() + probe_slots * pr()) * 3 * sizeof(cl_int);
    const std::uint64_t grid_bytes = static_cast<std::uint64_t>(cells) * (5 * sizeof(cl_int) + 2);
    const std::uint64_t surface_bytes = static_cast<std::uint64_t>(surface_slots) * 16 * (11 + kPlanesPerSlot);
    const std::uint64_t total = field_bytes + table_bytes + grid_bytes + surface_bytes;
    impl.check_allocation("gather volume: the field", field_bytes, total);
    impl.check_allocation("gather volume: the ray tables", table_bytes, total);

    cl::CommandQueue& q = impl.queue;
    if (!previous || surface_at.size() != slot_at.size() || march_occluders.size() != slot_occluder_at.size()) {
      surface_at = DeviceBuffer<cl_int>(impl, slot_at.size(), CL_MEM_READ_ONLY);
      surface_at.write(q, slot_at);
      march_occluders = DeviceBuffer<cl_int>(impl, slot_occluder_at.size(), CL_MEM_READ_ONLY);
      march_occluders.write(q, slot_occluder_at);
    } else {
      for (const CellBox& b : table_region) {
        const auto at = extent_of(b.lo);
        const auto size = extent_of(b.hi - b.lo + glm::ivec3(1));
        surface_at.write_box(q, slot_at, grid_extent(), 2, at, size);
        march_occluders.write_box(q, slot_occluder_at, grid_extent(), 1, at, size);
      }
    }
    march_planes = DeviceBuffer<cl_float4>(impl, new_planes.size(), CL_MEM_READ_ONLY);
    march_planes.write(q, new_planes);
    frame_buffer = DeviceBuffer<cl_float4>(impl, slot_frames.size(), CL_MEM_READ_ONLY);
    frame_buffer.write(q, slot_frames);
    normal_buffer = DeviceBuffer<cl_float4>(impl, normals.size(), CL_MEM_READ_ONLY);
    normal_buffer.write(q, normals);
    active_buffer = DeviceBuffer<cl_uchar>(impl, slot_active.size(), CL_MEM_READ_ONLY);
    active_buffer.write(q, slot_active);
    probe_cells = DeviceBuffer<cl_int>(impl, new_slot_cell.size(), CL_MEM_READ_ONLY);
    probe_cells.write(q, new_slot_cell);
    fill_cells = DeviceBuffer<cl_int>(impl, new_layout.fill_cells.size(), CL_MEM_READ_ONLY);
    fill_cells.write(q, new_layout.fill_cells);
    if (!previous || probe_of.size() != slot_probe_at.size() || solid_buffer.size() != new_solid.size()) {
      probe_of = DeviceBuffer<cl_int>(impl, slot_probe_at.size(), CL_MEM_READ_ONLY);
      probe_of.write(q, slot_probe_at);
      solid_buffer = DeviceBuffer<cl_uchar>(impl, new_solid.size(), CL_MEM_READ_ONLY);
      solid_buffer.write(q, new_solid);
    } else {
      // Only the boxes where they can have changed.
      for (const CellBox& b : layout_region) {
        probe_of.write_box(q, slot_probe_at, grid_extent(), 1, extent_of(b.lo), extent_of(b.hi - b.lo + glm::ivec3(1)));
      }
      for (const CellBox& b : *changed) {
        solid_buffer.write_box(q, new_solid, grid_extent(), 1, extent_of(b.lo), extent_of(b.hi - b.lo + glm::ivec3(1)));
      }
    }
    if (options.empty_space_skipping) {
      if (!changed) {
        clearance = ClearanceField(impl, grid.dims);
        clearance.compute(impl, solid_buffer.get());
      } else {
        clearance.update(impl, solid_buffer.get(), *changed);
      }
    }
    albedo_buffer = DeviceBuffer<cl_float4>(impl, slot_albedo.size(), CL_MEM_READ_ONLY);
    albedo_buffer.write(q, slot_albedo);

    // The light per slot: kept for the slots that stay, 0 for new and freed ones.
    const cl_float4 zero{{0.0f, 0.0f, 0.0f, 0.0f}};
    const std::size_t kept_surface_slots = previous ? surface_capacity : 0;
    const std::size_t kept_probe_slots = previous ? probe_capacity : 0;
    grow(impl, direct_buffer, surface_slots, kept_surface_slots);
    grow(impl, incident_buffer, surface_slots, kept_surface_slots);
    grow(impl, radiosity[0], surface_slots, 0);
    grow(impl, radiosity[1], surface_slots, 0);
    grow(impl, surface_hit_cells, surface_slots * sr(), kept_surface_slots * sr());
    grow(impl, surface_hits, surface_slots * sr(), kept_surface_slots * sr());
    grow(impl, probe_hit_cells, probe_slots * pr(), kept_probe_slots * pr());
    grow(impl, probe_hits, probe_slots * pr(), kept_probe_slots * pr());
    if (previous) {
      // A surface cell that stays keeps its incident light, even where its rays start or turn differently now;
      // new surface cells and slots freed now start dark (slots free before are dark already), run by run.
      const auto dark = [&](std::size_t slot) {
        return fresh_slot[slot] != 0 || (slot_active[slot] == 0 && slot < active.size() && active[slot] != 0);
      };
      for (std::size_t slot = 0; slot < surface_slots;) {
        if (!dark(slot)) {
          ++slot;
          continue;
        }
        std::size_t end = slot + 1;
        while (end < surface_slots && dark(end)) ++end;
        q.enqueueFillBuffer(incident_buffer.get(), zero, slot * sizeof(cl_float4), (end - slot) * sizeof(cl_float4));
        slot = end;
      }
    } else {
      direct_buffer.fill(q, zero);
      incident_buffer.fill(q, zero);
    }
    radiosity[0].fill(q, zero);
    radiosity[1].fill(q, zero);
    host_radiosity.assign(surface_slots, zero);
    if (options.storage == Storage::Half) {
      if (field_half.bytes() == 0) field_half = DeviceBuffer<cl_ushort>(impl, cells * kGatherCoefficients);
    } else if (field_float.bytes() == 0) {
      field_float = DeviceBuffer<cl_float>(impl, cells * kGatherCoefficients);
    }
    if (previous) {
      // The projection writes every open cell: of the others only those that turned solid here hold a value.
      for (const CellBox& b : *changed) clear_field_in(q, b);
    } else {
      clear_field(q);
    }

    solid = new_solid;
    layout = std::move(new_layout);
    slot_normals = std::move(normals);
    slot_planes = std::move(new_planes);
    frames = std::move(slot_frames);
    albedo4 = std::move(slot_albedo);
    active = std::move(slot_active);
    surface_slot = std::move(new_surface_slot);
    surface_cells = given;
    slot_surface = std::move(new_slot_surface);
    probe_slot = std::move(new_probe_slot);
    slot_cell = std::move(new_slot_cell);
    surface_capacity = surface_slots;
    probe_capacity = probe_slots;
    surfaces = n;
    current = 0;
    bounces = 0;
    open_valid = false;
    hits_downloaded = false;
    rays.surface_rays = options.surface_rays;
    rays.probe_rays = options.probe_rays;
    rays.lattice_stride = options.lattice_stride;
    rays.probe_cells.clear();  // (copied from the layout with the hits, when read)
    rays.fill_cells.clear();
    rays.surface_hits.clear();
    rays.probe_hits.clear();
    rays.surface_at.clear();
    out.surface_retrace = std::move(surface_retrace);
    out.probe_retrace = std::move(probe_retrace);
    return out;
  }

  glm::ivec3 coords_of(std::int32_t cell) const {
    const int c = cell;
    return glm::ivec3(c % grid.dims.x, (c / grid.dims.x) % grid.dims.y, c / (grid.dims.x * grid.dims.y));
  }
  std::array<std::size_t, 3> grid_extent() const { return extent_of(grid.dims); }
  static std::array<std::size_t, 3> extent_of(const glm::ivec3& v) {
    return {static_cast<std::size_t>(v.x), static_cast<std::size_t>(v.y), static_cast<std::size_t>(v.z)};
  }

  /// A box per brick of kTableBrick cells that comes within `grow` cells of one of the cells or boxes, merged.
  std::vector<CellBox> brick_region(const std::vector<std::int32_t>& cell_list, const std::vector<CellBox>& boxes,
                                    int grow) const {
    std::vector<CellBox> around;
    around.reserve(cell_list.size() + boxes.size());
    for (const std::int32_t c : cell_list) {
      const glm::ivec3 at = coords_of(c);
      around.push_back(CellBox{at, at});
    }
    around.insert(around.end(), boxes.begin(), boxes.end());
    const glm::ivec3 bricks = (grid.dims + glm::ivec3(kTableBrick - 1)) / kTableBrick;
    std::vector<std::uint8_t> marked(static_cast<std::size_t>(bricks.x) * bricks.y * bricks.z, 0);
    for (CellBox b : around) {
      b.lo = glm::max(b.lo - glm::ivec3(grow), glm::ivec3(0)) / kTableBrick;
      b.hi = glm::min(b.hi + glm::ivec3(grow), grid.dims - glm::ivec3(1)) / kTableBrick;
      for (int k = b.lo.z; k <= b.hi.z; ++k)
        for (int j = b.lo.y; j <= b.hi.y; ++j)
          for (int i = b.lo.x; i <= b.hi.x; ++i)
            marked[static_cast<std::size_t>(i + bricks.x * (j + bricks.y * k))] = 1;
    }
    std::vector<CellBox> out;
    for (std::size_t m = 0; m < marked.size(); ++m) {
      if (marked[m] == 0) continue;
      const glm::ivec3 at(
          static_cast<int>(m % static_cast<std::size_t>(bricks.x)),
          static_cast<int>((m / static_cast<std::size_t>(bricks.x)) % static_cast<std::size_t>(bricks.y)),
          static_cast<int>(m / (static_cast<std::size_t>(bricks.x) * static_cast<std::size_t>(bricks.y))));
      out.push_back(CellBox{at * kTableBrick,
                            glm::min(at * kTableBrick + glm::ivec3(kTableBrick - 1), grid.dims - glm::ivec3(1))});
    }
    return grown_and_merged(std::move(out), 0, grid.dims);
  }

  /// Finds the slot table's entries again in `boxes` (gather::surface_at_table's rules, on slots): a cell's own surface
  /// cells' slots (of two, in canonical order), or for a solid cell with an open face and none of its own those of
  /// its nearest neighbour among the 26 that has some (ties: the lower cell index), else -1; and the occluder map on
  /// slots (direct::occluder_map's rules with planar_only: of two own surface cells the last in canonical order).
  /// `slot_of`: per canonical surface cell its slot. Returns the cells whose entries differ from the last ones' or name
  /// a slot whose normal differs (the side a ray takes of two can change), or whose occluder differs or names a slot
  /// whose plane differs (where the rays are blocked), as a box per brick of 8 cells around those of the brick.
  std::vector<CellBox> update_slot_table(const std::vector<std::uint8_t>& new_solid, const SurfaceCells& given,
                                         const std::vector<std::int32_t>& slot_of,
                                         const std::vector<cl_float4>& normals,
                                         const std::vector<cl_float4>& new_planes, const std::vector<CellBox>& boxes) {
    const glm::ivec3 d = grid.dims;
    const auto normal_changed = [&](cl_int slot) {
      if (slot < 0) return false;
      const auto k = static_cast<std::size_t>(slot);
      if (k >= slot_normals.size()) return true;
      const cl_float4& a = normals[k];
      const cl_float4& b = slot_normals[k];
      return a.s[0] != b.s[0] || a.s[1] != b.s[1] || a.s[2] != b.s[2];
    };
    const auto plane_changed = [&](cl_int slot) {
      if (slot < 0) return false;
      const auto k = static_cast<std::size_t>(slot);
      if (kPlanesPerSlot * (k + 1) > slot_planes.size()) return true;
      for (std::size_t q = 0; q < kPlanesPerSlot; ++q) {
        const cl_float4& a = new_planes[kPlanesPerSlot * k + q];
        const cl_float4& b = slot_planes[kPlanesPerSlot * k + q];
        if (a.s[0] != b.s[0] || a.s[1] != b.s[1] || a.s[2] != b.s[2] || a.s[3] != b.s[3]) return true;
      }
      return false;
    };
    entry_changed.resize(cells);  // every entry read below is written first, in the same boxes
    for (const CellBox& b : boxes) {
      // The own surface cells (first canonical index, count) of the box grown by a cell.
      const CellBox h = grown_and_merged({b}, 1, d).front();
      const glm::ivec3 hs = h.hi - h.lo + glm::ivec3(1);
      const auto local = [&](int i, int j, int k) {
        return static_cast<std::size_t>((i - h.lo.x) + hs.x * ((j - h.lo.y) + hs.y * (k - h.lo.z)));
      };
      std::vector<std::int32_t> first(static_cast<std::size_t>(hs.x) * hs.y * hs.z, -1), count(first.size(), 0);
      for (int k = h.lo.z; k <= h.hi.z; ++k) {
        for (int j = h.lo.y; j <= h.hi.y; ++j) {
          const auto row_lo = static_cast<std::int32_t>(grid.index(h.lo.x, j, k));
          const auto row_hi = static_cast<std::int32_t>(grid.index(h.hi.x, j, k));
          for (auto it = std::lower_bound(given.cells.begin(), given.cells.end(), row_lo);
               it != given.cells.end() && *it <= row_hi; ++it) {
            const std::size_t l = local(*it % d.x, j, k);
            if (count[l] == 0) first[l] = static_cast<std::int32_t>(it - given.cells.begin());
            ++count[l];
          }
        }
      }
      constexpr int kFace[6][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
      for (int k = b.lo.z; k <= b.hi.z; ++k) {
        for (int j = b.lo.y; j <= b.hi.y; ++j) {
          for (int i = b.lo.x; i <= b.hi.x; ++i) {
            const std::size_t c = grid.index(i, j, k);
            std::size_t from = local(i, j, k);
            const cl_int occluder =
                new_solid[c] == 0
                    ? direct::kOpenCell
                    : (count[from] >= 1 &&
                               given.occluder_planes[static_cast<std::size_t>(first[from] + count[from] - 1)] != 0
                           ? slot_of[static_cast<std::size_t>(first[from] + count[from] - 1)]
                           : direct::kSolidCell);
            const bool occluder_changed = occluder != slot_occluder_at[c] || plane_changed(occluder);
            slot_occluder_at[c] = occluder;
            if (count[from] == 0 && new_solid[c] != 0) {
              bool open_face = false;
              for (const auto& f : kFace) {
                const int a = i + f[0], e = j + f[1], g = k + f[2];
                if (grid.inside(a, e, g) && new_solid[grid.index(a, e, g)] == 0) open_face = true;
              }
              int best_distance = std::numeric_limits<int>::max();
              std::size_t best_cell = cells;
              for (int dz = -1; dz <= 1 && open_face; ++dz) {
                for (int dy = -1; dy <= 1; ++dy) {
                  for (int dx = -1; dx <= 1; ++dx) {
                    const int a = i + dx, e = j + dy, g = k + dz;
                    if (!grid.inside(a, e, g) || count[local(a, e, g)] == 0) continue;
                    const std::size_t nc = grid.index(a, e, g);
                    const int distance = dx * dx + dy * dy + dz * dz;
                    if (distance < best_distance || (distance == best_distance && nc < best_cell)) {
                      best_distance = distance;
                      best_cell = nc;
                      from = local(a, e, g);
                    }
                  }
                }
              }
            }
            const cl_int a = count[from] >= 1 ? slot_of[static_cast<std::size_t>(first[from])] : -1;
            const cl_int e = count[from] >= 2 ? slot_of[static_cast<std::size_t>(first[from]) + 1] : -1;
            entry_changed[c] = (occluder_changed || a != slot_at[2 * c] || e != slot_at[2 * c + 1] ||
                                normal_changed(a) || normal_changed(e))
                                   ? 1
                                   : 0;
            slot_at[2 * c] = a;
            slot_at[2 * c + 1] = e;
          }
        }
      }
    }
    return changed_boxes(grid.dims, 8, boxes, [&](std::size_t c) { return entry_changed[c] != 0; });
  }

  /// Traces every ray of every slot in use.
  void trace_all(Device::Impl& impl) {
    trace_all_surface(impl);
    trace_all_probe(impl);
  }
  void trace_all_surface(Device::Impl& impl) {
    trace_surface.bind(frame_buffer.get(), active_buffer.get(), static_cast<cl_uint>(surface_capacity),
                       local_dirs.get(), static_cast<cl_uint>(sr()), solid_buffer.get(), clearance_buffer(),
                       march_occluders.get(), march_planes.get(), grid.dims.x, grid.dims.y, grid.dims.z,
                       surface_at.get(), normal_buffer.get(), surface_hit_cells.get(), surface_hits.get());
    if (surface_capacity > 0)
      impl.enqueue(trace_surface.get(), cl::NDRange(round_up(surface_capacity, kRoundUp), sr()));
  }
  void trace_all_probe(Device::Impl& impl) {
    trace_probe.bind(probe_cells.get(), static_cast<cl_uint>(probe_capacity), sphere_dirs.get(),
                     static_cast<cl_uint>(pr()), solid_buffer.get(), clearance_buffer(), march_occluders.get(),
                     march_planes.get(), grid.dims.x, grid.dims.y, grid.dims.z, surface_at.get(), normal_buffer.get(),
                     probe_hit_cells.get(), probe_hits.get());
    if (probe_capacity > 0) impl.enqueue(trace_probe.get(), cl::NDRange(round_up(probe_capacity, kRoundUp), pr()));
  }

  /// The open cells and their centres, the occluder map and the surface cells' planes, for the lights' field.
  void make_open_cells(Device::Impl& impl) {
    if (open_valid) return;
    const std::vector<std::int32_t> occluder_map = direct::occluder_map(grid, solid, surface_cells);
    occluders = DeviceBuffer<cl_int>(impl, occluder_map.size(), CL_MEM_READ_ONLY);
    occluders.write(impl.queue, occluder_map);
    const std::vector<cl_float4> plane_table = direct::occluder_planes(grid, surface_cells);
    planes = DeviceBuffer<cl_float4>(impl, plane_table.size(), CL_MEM_READ_ONLY);
    planes.write(impl.queue, plane_table);
    std::vector<std::int32_t> open_cells;
    std::vector<cl_float4> centres;
    for (std::size_t c = 0; c < cells; ++c) {
      if (solid[c] != 0) continue;
      open_cells.push_back(static_cast<std::int32_t>(c));
      const int i = static_cast<int>(c % static_cast<std::size_t>(grid.dims.x));
      const int j =
          static_cast<int>((c / static_cast<std::size_t>(grid.dims.x)) % static_cast<std::size_t>(grid.dims.y));
      const int k =
          static_cast<int>(c / (static_cast<std::size_t>(grid.dims.x) * static_cast<std::size_t>(grid.dims.y)));
      const glm::vec3 centre(static_cast<float>(i) + 0.5f, static_cast<float>(j) + 0.5f, static_cast<float>(k) + 0.5f);
      centres.push_back(float4_of(grid.grid_to_world_point(centre)));
      centres.push_back(float4_of(glm::vec3(0.0f)));
      centres.push_back(float4_of(centre));
    }
    impl.check_allocation("gather volume: the open cells for the lights' field",
                          static_cast<std::uint64_t>(open_cells.size()) * (sizeof(cl_int) + 48),
                          static_cast<std::uint64_t>(open_cells.size()) * (sizeof(cl_int) + 48));
    open_count = open_cells.size();
    open_buffer = DeviceBuffer<cl_int>(impl, open_cells.size(), CL_MEM_READ_ONLY);
    open_buffer.write(impl.queue, open_cells);
    open_packed = DeviceBuffer<cl_float4>(impl, centres.size(), CL_MEM_READ_ONLY);
    open_packed.write(impl.queue, centres);
    open_valid = true;
  }

  /// A per-slot array in canonical order.
  std::vector<glm::vec3> canonical(const std::vector<cl_float4>& per_slot) const {
    std::vector<glm::vec3> out(surfaces);
    for (std::size_t c = 0; c < surfaces; ++c) {
      const cl_float4& v = per_slot[static_cast<std::size_t>(surface_slot[c])];
      out[c] = glm::vec3(v.s[0], v.s[1], v.s[2]);
    }
    return out;
  }
};

GatherVolume::GatherVolume(Device device, const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                           const SurfaceCells& surfaces, const GatherOptions& options)
    : state_(std::make_unique<State>(std::move(device))) {
  const auto started = std::chrono::steady_clock::now();
  options.validate();
  march::check_solid(grid, solid, "gather volume");
  State& st = *state_;
  st.grid = grid;
  st.options = options;
  st.cells = grid.cell_count();
  st.lights_per_chunk = direct::lights_per_chunk(grid.dims);
  Device::Impl& impl = st.device.impl();
  with_device_errors("setting up the gather volume", [&] {
    st.build_kernels(impl);
    std::vector<cl_float4> local, sphere;
    for (const glm::vec3& d : cosine_ray_directions(options.surface_rays)) local.push_back(float4_of(d));
    for (const glm::vec3& d : sphere_ray_directions(options.probe_rays)) sphere.push_back(float4_of(d));
    st.local_dirs = DeviceBuffer<cl_float4>(impl, local.size(), CL_MEM_READ_ONLY);
    st.local_dirs.write(impl.queue, local);
    st.sphere_dirs = DeviceBuffer<cl_float4>(impl, sphere.size(), CL_MEM_READ_ONLY);
    st.sphere_dirs.write(impl.queue, sphere);
    const auto upload_buckets = [&](const std::vector<glm::vec3>& dirs, DeviceBuffer<cl_float4>& cones,
                                    DeviceBuffer<cl_int>& order, cl_uint& count) {
      const DirectionBuckets b = direction_buckets(dirs);
      cones = DeviceBuffer<cl_float4>(impl, b.cones.size(), CL_MEM_READ_ONLY);
      cones.write(impl.queue, b.cones);
      order = DeviceBuffer<cl_int>(impl, b.order.size(), CL_MEM_READ_ONLY);
      order.write(impl.queue, b.order);
      count = static_cast<cl_uint>(b.cones.size() / 2);
    };
    upload_buckets(cosine_ray_directions(options.surface_rays), st.surface_buckets, st.surface_order,
                   st.surface_bucket_count);
    upload_buckets(sphere_ray_directions(options.probe_rays), st.probe_buckets, st.probe_order, st.probe_bucket_count);
    st.set_geometry(impl, solid, surfaces, nullptr, nullptr);
    st.trace_all(impl);
    impl.queue.finish();
  });
  st.trace_seconds = seconds_since(started);
  st.last_update = GatherUpdate{};
  st.last_update.rays = st.surface_ray_count() + st.probe_ray_count();
  st.last_update.rays_traced = st.last_update.rays;
  st.last_update.seconds = st.trace_seconds;
}

GatherUpdate GatherVolume::update_geometry(const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
                                           const std::vector<std::int32_t>& previous,
                                           const std::vector<CellBox>& changed) {
  State& st = *state_;
  const auto started = std::chrono::steady_clock::now();
  if (previous.size() != surfaces.size()) {
    throw UsageError("gather volume: " + std::to_string(previous.size()) + " previous indices for " +
                     std::to_string(surfaces.size()) + " surface cells");
  }
  for (const CellBox& b : changed) {
    if (b.empty() || b.lo.x < 0 || b.lo.y < 0 || b.lo.z < 0 || b.hi.x >= st.grid.dims.x || b.hi.y >= st.grid.dims.y ||
        b.hi.z >= st.grid.dims.z) {
      throw UsageError("gather volume: the changed box " + b.describe() + " is empty or leaves the grid");
    }
  }
  Device::Impl& impl = st.device.impl();
  GatherUpdate report;
  with_device_errors("updating the gather volume's geometry", [&] {
    const State::SlotChanges slots = st.set_geometry(impl, solid, surfaces, &changed, &previous);
    // A ray keeps its entry unless its march can meet a cell whose solidity changed (the changed boxes) or reach a
    // cell where it would take another surface cell (the slot table's changed entries).
    std::vector<CellBox> reach = slots.taken_changed;
    reach.insert(reach.end(), changed.begin(), changed.end());
    reach = grown_and_merged(reach, 0, st.grid.dims);
    if (reach.size() > kMaxMarkBoxes) {  // the kernels test at most that many: one box around them all
      CellBox all = reach.front();
      for (const CellBox& b : reach) {
        all.lo = glm::min(all.lo, b.lo);
        all.hi = glm::max(all.hi, b.hi);
      }
      reach = {all};
    }
    std::vector<cl_float4> boxes;
    for (const CellBox& b : reach) {
      const glm::vec3 lo = glm::vec3(b.lo) - glm::vec3(kMarkMargin);
      const glm::vec3 hi = glm::vec3(b.hi + glm::ivec3(1)) + glm::vec3(kMarkMargin);
      boxes.push_back(float4_of(lo));
      boxes.push_back(float4_of(hi));
      // The bounding sphere, a cell wider: the kernels' first, cheaper test, far from its rounding.
      boxes.push_back(float4_of(0.5f * (lo + hi), 0.5f * glm::length(hi - lo) + 1.0f));
    }
    {  // The sphere around them all (the kernels' first test per bucket of directions).
      glm::vec3 lo(std::numeric_limits<float>::max()), hi(-std::numeric_limits<float>::max());
      for (const CellBox& b : reach) {
        lo = glm::min(lo, glm::vec3(b.lo) - glm::vec3(kMarkMargin));
        hi = glm::max(hi, glm::vec3(b.hi + glm::ivec3(1)) + glm::vec3(kMarkMargin));
      }
      if (reach.empty()) lo = hi = glm::vec3(0.0f);
      boxes.push_back(float4_of(0.5f * (lo + hi), 0.5f * glm::length(hi - lo) + 1.0f));
    }
    DeviceBuffer<cl_float4> box_buffer(impl, boxes.size(), CL_MEM_READ_ONLY);
    box_buffer.write(impl.queue, boxes);
    const cl_uint box_count = static_cast<cl_uint>(reach.size());

    // The listed rays' buffer: a sixteenth of the rays (a change that reaches more traces them all).
    const std::size_t capacity =
        std::max<std::size_t>(1u << 16, (st.surface_capacity * st.sr() + st.probe_capacity * st.pr()) / 16);
    if (st.listed.size() != capacity) st.listed = DeviceBuffer<cl_uint>(impl, capacity);
    if (st.listed_count.size() != 1) st.listed_count = DeviceBuffer<cl_uint>(impl, 1);
    const auto listed_capacity = static_cast<cl_uint>(st.listed.size());
    // The surface rays.
    {
      DeviceBuffer<cl_uchar> retrace(impl, slots.surface_retrace.size(), CL_MEM_READ_ONLY);
      retrace.write(impl.queue, slots.surface_retrace);
      st.listed_count.fill(impl.queue, cl_uint(0));
      st.mark_surface.bind(st.frame_buffer.get(), st.active_buffer.get(), retrace.get(),
                           static_cast<cl_uint>(st.surface_capacity), st.local_dirs.get(),
                           static_cast<cl_uint>(st.sr()), st.surface_buckets.get(), st.surface_bucket_count,
                           st.surface_order.get(), st.surface_hit_cells.get(), box_buffer.get(), box_count, kMarkMargin,
                           st.grid.dims.x, st.grid.dims.y, st.listed.get(), listed_capacity, st.listed_count.get());
      if (st.surface_capacity > 0) {
        impl.enqueue(st.mark_surface.get(), cl::NDRange(round_up(st.surface_capacity, kRoundUp)),
                     cl::NDRange(kRoundUp));
      }
      const cl_uint n = st.listed_count.read(impl.queue).at(0);
      if (n > listed_capacity) {
        st.trace_all_surface(impl);
        report.surface_rays_traced = st.surface_ray_count();
      } else if (n > 0) {
        st.retrace_surface.bind(st.listed.get(), n, st.frame_buffer.get(), st.local_dirs.get(),
                                static_cast<cl_uint>(st.sr()), st.solid_buffer.get(), st.clearance_buffer(),
                                st.march_occluders.get(), st.march_planes.get(), st.grid.dims.x, st.grid.dims.y,
                                st.grid.dims.z, st.surface_at.get(), st.normal_buffer.get(), st.surface_hit_cells.get(),
                                st.surface_hits.get());
        impl.enqueue(st.retrace_surface.get(), cl::NDRange(round_up(n, kRoundUp)), cl::NDRange(kRoundUp));
        report.surface_rays_traced = n;
      }
      impl.queue.finish();  // `retrace` goes out of scope, `listed` is taken again
    }
    // The probe rays.
    {
      DeviceBuffer<cl_uchar> retrace(impl, slots.probe_retrace.size(), CL_MEM_READ_ONLY);
      retrace.write(impl.queue, slots.probe_retrace);
      st.listed_count.fill(impl.queue, cl_uint(0));
      st.mark_probe.bind(st.probe_cells.get(), retrace.get(), static_cast<cl_uint>(st.probe_capacity),
                         st.sphere_dirs.get(), static_cast<cl_uint>(st.pr()), st.probe_buckets.get(),
                         st.probe_bucket_count, st.probe_order.get(), st.probe_hit_cells.get(), box_buffer.get(),
                         box_count, kMarkMargin, st.grid.dims.x, st.grid.dims.y, st.listed.get(), listed_capacity,
                         st.listed_count.get());
      if (st.probe_capacity > 0) {
        impl.enqueue(st.mark_probe.get(), cl::NDRange(round_up(st.probe_capacity, kRoundUp)), cl::NDRange(kRoundUp));
      }
      const cl_uint n = st.listed_count.read(impl.queue).at(0);
      if (n > listed_capacity) {
        st.trace_all_probe(impl);
        report.probe_rays_traced = st.probe_ray_count();
      } else if (n > 0) {
        st.retrace_probe.bind(st.listed.get(), n, st.probe_cells.get(), st.sphere_dirs.get(),
                              static_cast<cl_uint>(st.pr()), st.solid_buffer.get(), st.clearance_buffer(),
                              st.march_occluders.get(), st.march_planes.get(), st.grid.dims.x, st.grid.dims.y,
                              st.grid.dims.z, st.surface_at.get(), st.normal_buffer.get(), st.probe_hit_cells.get(),
                              st.probe_hits.get());
        impl.enqueue(st.retrace_probe.get(), cl::NDRange(round_up(n, kRoundUp)), cl::NDRange(kRoundUp));
        report.probe_rays_traced = n;
      }
      impl.queue.finish();
    }
    // The field stays cleared until set_direct()'s radiosity is projected.
  });
  st.field_stale = true;
  report.rays = st.surface_ray_count() + st.probe_ray_count();
  report.rays_traced = report.surface_rays_traced + report.probe_rays_traced;
  report.seconds = seconds_since(started);
  st.last_update = report;
  return report;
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
  Device::Impl& impl = st.device.impl();
  with_device_errors("setting the direct light of the gather volume", [&] {
    const cl_float4 zero{{0.0f, 0.0f, 0.0f, 0.0f}};
    std::vector<cl_float4> e(st.surface_capacity, zero);
    if (keep_indirect) e = st.incident_buffer.read(impl.queue);
    std::vector<cl_float4> d(st.surface_capacity, zero), b(st.surface_capacity, zero);
    for (std::size_t c = 0; c < st.surfaces; ++c) {
      const auto slot = static_cast<std::size_t>(st.surface_slot[c]);
      const cl_float4& a = st.albedo4[slot];
      const glm::vec3& x = direct[c];
      const cl_float4 y = e[slot];
      d[slot] = float4_of(x);
      b[slot] = float4_of(glm::vec3(a.s[0] * (x.x + y.s[0]), a.s[1] * (x.y + y.s[1]), a.s[2] * (x.z + y.s[2])));
    }
    for (std::size_t slot = 0; slot < st.surface_capacity; ++slot) {
      if (st.active[slot] == 0) e[slot] = zero;
    }
    st.direct_buffer.write(impl.queue, d);
    st.incident_buffer.write(impl.queue, e);
    st.current = 0;
    st.radiosity[0].write(impl.queue, b);
    st.host_radiosity = std::move(b);
    impl.queue.finish();
  });
  // The projection writes every open cell (solid cells stay as set_geometry cleared them).
  st.field_stale = true;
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
                   1.0f / static_cast<float>(st.options.surface_rays), static_cast<cl_uint>(st.surface_capacity),
                   st.active_buffer.get(), st.radiosity[st.current].get(), st.direct_buffer.get(),
                   st.albedo_buffer.get(), st.incident_buffer.get(), st.radiosity[next].get());
    if (st.surface_capacity > 0) impl.enqueue(st.bounce.get(), cl::NDRange(round_up(st.surface_capacity, kRoundUp)));
    std::vector<cl_float4> after = st.radiosity[next].read(impl.queue);
    const std::vector<cl_float4>& before = st.host_radiosity;
    st.current = next;
    st.project_field(impl);
    st.field_stale = false;
    float largest = 0.0f, largest_change = 0.0f;
    for (std::size_t s = 0; s < st.surface_capacity; ++s) {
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
  with_device_errors("the open cells of the lights' field", [&] { st.make_open_cells(impl); });
  const std::size_t open = st.open_count;
  if (lights.size() > std::numeric_limits<cl_uint>::max() / 5 ||
      chunks * open * 3 > std::numeric_limits<cl_uint>::max()) {
    throw UsageError("gather volume: " + std::to_string(lights.size()) + " lights on " + std::to_string(open) +
                     " open cells are too many for one launch");
  }
  const std::vector<cl_float4> packed = direct::pack_lights(st.grid, lights, DirectLightOptions{});
  const std::uint64_t partial_bytes = static_cast<std::uint64_t>(chunks * open * 3) * sizeof(cl_float4);
  impl.check_allocation("gather volume: the partial sums of " + std::to_string(chunks) + " chunks of lights",
                        partial_bytes, partial_bytes);
  st.field_stale = false;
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
  State& st = *state_;
  Device::Impl& impl = st.device.impl();
  std::vector<float> planes;
  with_device_errors("reading the gather field", [&] {
    st.ensure_field(impl);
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
  std::vector<float> out(state_->cells * 3, 0.0f);
  for (std::size_t c = 0; c < state_->cells; ++c) {
    if (state_->solid[c] != 0) continue;  // a solid cell holds surface records, no c0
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
  return st.canonical(st.host_radiosity);
}

std::vector<glm::vec3> GatherVolume::incident() const {
  const State& st = *state_;
  return with_device_errors("reading the incident light",
                            [&] { return st.canonical(st.incident_buffer.read(st.device.impl().queue)); });
}

std::vector<glm::vec3> GatherVolume::lookup(const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                            float offset_cells) const {
  State& st = *state_;
  with_device_errors("projecting the gather field", [&] { st.ensure_field(st.device.impl()); });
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

const GatherRays& GatherVolume::rays() const {
  State& st = *state_;
  if (!st.hits_downloaded) {
    // In canonical order (surface cells and probes ascending by cell), the surface slots taken as surface cells.
    with_device_errors("reading the ray tables", [&] {
      cl::CommandQueue& q = st.device.impl().queue;
      const std::vector<cl_int> surface = st.surface_hits.read(q);
      const std::vector<cl_int> probe = st.probe_hits.read(q);
      const auto taken = [&](cl_int slot) {
        if (slot < 0) return std::int32_t(-1);
        if (static_cast<std::size_t>(slot) >= st.slot_surface.size()) {
          throw DeviceError("the gather volume's ray tables hold surface slot " + std::to_string(slot) + " of " +
                            std::to_string(st.slot_surface.size()));
        }
        return st.slot_surface[static_cast<std::size_t>(slot)];
      };
      st.rays.surface_hits.assign(st.surface_ray_count(), -1);
      for (std::size_t c = 0; c < st.surfaces; ++c) {
        const std::size_t from = static_cast<std::size_t>(st.surface_slot[c]) * st.sr();
        for (std::size_t r = 0; r < st.sr(); ++r) st.rays.surface_hits[c * st.sr() + r] = taken(surface[from + r]);
      }
      st.rays.probe_cells = st.layout.probe_cells;
      st.rays.fill_cells = st.layout.fill_cells;
      st.rays.surface_at.resize(st.slot_at.size());
      for (std::size_t e = 0; e < st.slot_at.size(); ++e) st.rays.surface_at[e] = taken(st.slot_at[e]);
      st.rays.probe_hits.assign(st.probe_ray_count(), -1);
      for (std::size_t p = 0; p < st.probe_count(); ++p) {
        const std::size_t from = static_cast<std::size_t>(st.probe_slot[p]) * st.pr();
        for (std::size_t r = 0; r < st.pr(); ++r) st.rays.probe_hits[p * st.pr() + r] = taken(probe[from + r]);
      }
    });
    st.hits_downloaded = true;
  }
  return st.rays;
}
const GatherUpdate& GatherVolume::last_update() const { return state_->last_update; }
const GatherOptions& GatherVolume::options() const { return state_->options; }
const GridSpec& GatherVolume::grid() const { return state_->grid; }
const std::vector<std::uint8_t>& GatherVolume::solid() const { return state_->solid; }
double GatherVolume::trace_seconds() const { return state_->trace_seconds; }
double GatherVolume::last_seconds() const { return state_->last_seconds; }
int GatherVolume::bounces_run() const { return state_->bounces; }
std::size_t GatherVolume::probe_count() const { return state_->probe_count(); }
std::size_t GatherVolume::surface_count() const { return state_->surfaces; }

std::uint64_t GatherVolume::device_bytes() const {
  const State& st = *state_;
  return st.clearance.bytes() + st.march_occluders.bytes() + st.march_planes.bytes() + st.surface_hits.bytes() +
         st.probe_hits.bytes() + st.surface_hit_cells.bytes() + st.probe_hit_cells.bytes() + st.surface_at.bytes() +
         st.frame_buffer.bytes() + st.normal_buffer.bytes() + st.occluders.bytes() + st.planes.bytes() +
         st.probe_cells.bytes() + st.fill_cells.bytes() + st.probe_of.bytes() + st.open_buffer.bytes() +
         st.open_packed.bytes() + st.solid_buffer.bytes() + st.direct_buffer.bytes() + st.albedo_buffer.bytes() +
         st.incident_buffer.bytes() + st.radiosity[0].bytes() + st.radiosity[1].bytes() + st.field_float.bytes() +
         st.field_half.bytes() + st.listed.bytes() + st.listed_count.bytes();
}

std::string GatherVolume::description() const {
  const State& st = *state_;
  std::ostringstream s;
  s << "directional: " << st.options.surface_rays << " rays per surface cell, " << st.layout.probe_cells.size()
    << " probes of " << st.options.probe_rays << " rays, " << st.layout.fill_cells.size()
    << " cells interpolated (lattice stride " << st.options.lattice_stride << "), " << to_string(st.options.storage)
    << " field";
  return s.str();
}

}  // namespace irvol
