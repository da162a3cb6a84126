// Voxelization (docs/method.md section 2): every cell whose closed box overlaps a triangle becomes solid.
//
// The CPU reference and kernels/voxelize.cl run the same candidate loop and the same float operations in
// the same order (no FMA contraction on either side), so their masks agree byte for byte. Any change to
// the overlap test or the loop here must be made there too.
#include "irvol/voxelize.hpp"

#include <cmath>
#include <algorithm>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "cl/device_impl.hpp"
#include "cl/typed_kernel.hpp"
#include "irvol/device.hpp"
#include "irvol/error.hpp"
#include "voxelize/candidate_range.hpp"

namespace irvol {
namespace {

static_assert(sizeof(glm::vec3) == 3 * sizeof(float), "triangles are uploaded as packed floats");

float min3(float a, float b, float c) {
  const float ab = a < b ? a : b;
  return ab < c ? ab : c;
}
float max3(float a, float b, float c) {
  const float ab = a > b ? a : b;
  return ab > c ? ab : c;
}

/// True when the projections p0..p2 of the triangle onto an axis lie strictly beyond the box's projected
/// radius r on one side. A zero axis gives p = r = 0 and never separates.
bool separated(float p0, float p1, float p2, float r) { return min3(p0, p1, p2) > r || max3(p0, p1, p2) < -r; }

/// A triangle with what the separating-axis test needs that does not depend on the box.
struct PreparedTriangle {
  glm::vec3 v[3];
  glm::vec3 edge[3];  ///< v1 - v0, v2 - v1, v0 - v2, taken before translation (one rounding fewer)
  glm::vec3 normal;   ///< edge0 x edge1; zero for degenerate triangles, whose plane axis then separates nothing
};

PreparedTriangle prepare(const glm::vec3& a, const glm::vec3& b, const glm::vec3& c) {
  PreparedTriangle t;
  t.v[0] = a;
  t.v[1] = b;
  t.v[2] = c;
  t.edge[0] = glm::vec3(b.x - a.x, b.y - a.y, b.z - a.z);
  t.edge[1] = glm::vec3(c.x - b.x, c.y - b.y, c.z - b.z);
  t.edge[2] = glm::vec3(a.x - c.x, a.y - c.y, a.z - c.z);
  const glm::vec3& e0 = t.edge[0];
  const glm::vec3& e1 = t.edge[1];
  t.normal = glm::vec3(e0.y * e1.z - e0.z * e1.y, e0.z * e1.x - e0.x * e1.z, e0.x * e1.y - e0.y * e1.x);
  return t;
}

/// Separating-axis test of a prepared triangle against the closed box centre +- half (Akenine-Moller 2001:
/// the box's three face normals, the triangle's normal, and the nine products edge x box axis). Every axis
/// projects all three vertices, so an axis computed inexactly (a nearly degenerate triangle's normal) can
/// only fail to separate, never separate wrongly. Mirrored operation for operation in kernels/voxelize.cl.
bool overlaps(const PreparedTriangle& t, const glm::vec3& centre, const glm::vec3& half) {
  glm::vec3 w[3];
  for (int i = 0; i < 3; ++i) {
    w[i] = glm::vec3(t.v[i].x - centre.x, t.v[i].y - centre.y, t.v[i].z - centre.z);
  }
  // The box's face normals: the triangle's bounding box against the box.
  if (separated(w[0].x, w[1].x, w[2].x, half.x)) return false;
  if (separated(w[0].y, w[1].y, w[2].y, half.y)) return false;
  if (separated(w[0].z, w[1].z, w[2].z, half.z)) return false;

  // The triangle's normal: the plane against the box.
  {
    const glm::vec3& n = t.normal;
    const float r = half.x * std::fabs(n.x) + half.y * std::fabs(n.y) + half.z * std::fabs(n.z);
    float p[3];
    for (int i = 0; i < 3; ++i) p[i] = n.x * w[i].x + n.y * w[i].y + n.z * w[i].z;
    if (separated(p[0], p[1], p[2], r)) return false;
  }

  // Each edge crossed with each box axis: e x X = (0, e.z, -e.y), e x Y = (-e.z, 0, e.x), e x Z = (e.y, -e.x, 0).
  for (const glm::vec3& e : t.edge) {
    float p[3];
    const float rx = half.y * std::fabs(e.z) + half.z * std::fabs(e.y);
    for (int i = 0; i < 3; ++i) p[i] = e.z * w[i].y - e.y * w[i].z;
    if (separated(p[0], p[1], p[2], rx)) return false;

    const float ry = half.x * std::fabs(e.z) + half.z * std::fabs(e.x);
    for (int i = 0; i < 3; ++i) p[i] = e.x * w[i].z - e.z * w[i].x;
    if (separated(p[0], p[1], p[2], ry)) return false;

    const float rz = half.x * std::fabs(e.y) + half.y * std::fabs(e.x);
    for (int i = 0; i < 3; ++i) p[i] = e.y * w[i].x - e.x * w[i].y;
    if (separated(p[0], p[1], p[2], rz)) return false;
  }
  return true;
}

using voxelize::candidate_range;

bool all_finite(const glm::vec3& a, const glm::vec3& b, const glm::vec3& c) {
  for (int axis = 0; axis < 3; ++axis) {
    if (!std::isfinite(a[axis]) || !std::isfinite(b[axis]) || !std::isfinite(c[axis])) return false;
  }
  return true;
}

/// Grid-space coordinates are floats: beyond 2^24 cells along an axis, cell indices (and the clamp in
/// candidate_range) are no longer exact.
constexpr int kMaxCellsPerAxis = 1 << 24;

void check_dims(const glm::ivec3& dims, const char* what) {
  const std::string size = std::to_string(dims.x) + "x" + std::to_string(dims.y) + "x" + std::to_string(dims.z);
  if (dims.x <= 0 || dims.y <= 0 || dims.z <= 0) {
    throw UsageError(std::string(what) + ": the grid size " + size + " has no cells");
  }
  if (dims.x > kMaxCellsPerAxis || dims.y > kMaxCellsPerAxis || dims.z > kMaxCellsPerAxis) {
    throw UsageError(std::string(what) + ": the grid size " + size + " exceeds " + std::to_string(kMaxCellsPerAxis) +
                     " cells along an axis");
  }
}

/// Flood fill from the border, scanline by scanline: a popped seed grows into the whole run of fillable cells
/// along x, which is marked, and the first cell of every fillable run beside it (rows j +- 1, k +- 1) becomes a
/// seed. Each cell is marked once and each run seeded at most four times per neighbouring run, so the work is
/// O(cells) with no recursion; the stack holds cell indices of type Index (32-bit where the grid allows).
/// Returns 1 for every cell reached from outside the grid.
template <class Index>
std::vector<std::uint8_t> reach_from_border(const std::vector<std::uint8_t>& solid, const glm::ivec3& dims) {
  const auto nx = static_cast<std::size_t>(dims.x);
  const auto ny = static_cast<std::size_t>(dims.y);
  const auto nz = static_cast<std::size_t>(dims.z);
  std::vector<std::uint8_t> outside(solid.size(), 0);
  auto fillable = [&](std::size_t index) { return solid[index] == 0 && outside[index] == 0; };
  std::vector<Index> stack;
  // Pushes the first cell of each fillable run within cells [row + first, row + last].
  auto seed_runs = [&](std::size_t row, std::size_t first, std::size_t last) {
    bool in_run = false;
    for (std::size_t i = first; i <= last; ++i) {
      const bool f = fillable(row + i);
      if (f && !in_run) stack.push_back(static_cast<Index>(row + i));
      in_run = f;
    }
  };
  for (std::size_t k = 0; k < nz; ++k) {
    for (std::size_t j = 0; j < ny; ++j) {
      const std::size_t row = nx * (j + ny * k);
      if (k == 0 || k == nz - 1 || j == 0 || j == ny - 1) {
        seed_runs(row, 0, nx - 1);
      } else {  // rows inside the grid touch the border only at their two ends
        if (fillable(row)) stack.push_back(static_cast<Index>(row));
        if (fillable(row + nx - 1)) stack.push_back(static_cast<Index>(row + nx - 1));
      }
    }
  }
  while (!stack.empty()) {
    const std::size_t seed = stack.back();
    stack.pop_back();
    if (!fillable(seed)) continue;  // reached through another seed meanwhile
    const std::size_t row_number = seed / nx;
    const std::size_t row = row_number * nx;
    std::size_t first = seed - row;
    std::size_t last = first;
    while (first > 0 && fillable(row + first - 1)) --first;
    while (last + 1 < nx && fillable(row + last + 1)) ++last;
    for (std::size_t i = first; i <= last; ++i) outside[row + i] = 1;
    const std::size_t j = row_number % ny;
    const std::size_t k = row_number / ny;
    if (j > 0) seed_runs(row - nx, first, last);
    if (j + 1 < ny) seed_runs(row + nx, first, last);
    if (k > 0) seed_runs(row - nx * ny, first, last);
    if (k + 1 < nz) seed_runs(row + nx * ny, first, last);
  }
  return outside;
}

}  // namespace

bool triangle_box_overlap(const glm::vec3 triangle[3], const glm::vec3& box_centre, const glm::vec3& box_half) {
  return overlaps(prepare(triangle[0], triangle[1], triangle[2]), box_centre, box_half);
}

std::vector<glm::vec3> grid_space_triangles(const Scene& scene, const GridSpec& grid) {
  std::vector<glm::vec3> out;
  out.reserve(scene.triangle_count() * 3);
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    for (std::size_t corner = 0; corner < 3; ++corner) {
      const std::uint32_t index = scene.indices[3 * t + corner];
      if (index >= scene.positions.size()) {
        throw SceneError(scene.name + ": triangle " + std::to_string(t) + " uses vertex " + std::to_string(index) +
                         " of " + std::to_string(scene.positions.size()));
      }
      out.push_back(grid.world_to_grid(scene.positions[index]));
    }
  }
  return out;
}

namespace {

/// The candidate cells of triangle (a, b, c) within `box`, as the kernel clamps them; false when there are none
/// (or a vertex is not finite: every comparison would be false, i.e. overlap everywhere).
bool candidate_box(const glm::vec3& a, const glm::vec3& b, const glm::vec3& c, const glm::ivec3& dims,
                   const CellBox& box, int first[3], int last[3]) {
  if (!all_finite(a, b, c)) return false;
  for (int axis = 0; axis < 3; ++axis) {
    if (!candidate_range(min3(a[axis], b[axis], c[axis]), max3(a[axis], b[axis], c[axis]), dims[axis], first[axis],
                         last[axis])) {
      return false;
    }
    first[axis] = std::max(first[axis], box.lo[axis]);
    last[axis] = std::min(last[axis], box.hi[axis]);
    if (first[axis] > last[axis]) return false;
  }
  return true;
}

void check_box(const CellBox& box, const glm::ivec3& dims, const char* what) {
  for (int axis = 0; axis < 3; ++axis) {
    if (box.lo[axis] < 0 || box.hi[axis] >= dims[axis] || box.lo[axis] > box.hi[axis]) {
      throw UsageError(std::string(what) + ": the box of cells " + box.describe() + " is empty or leaves the grid");
    }
  }
}

}  // namespace

std::vector<std::uint8_t> voxelize_box_reference(const std::vector<glm::vec3>& triangles, const glm::ivec3& dims,
                                                 const CellBox& box) {
  check_dims(dims, "voxelize");
  check_box(box, dims, "voxelize");
  std::vector<std::uint8_t> solid(box.cell_count(), 0);
  const std::size_t box_nx = static_cast<std::size_t>(box.hi.x - box.lo.x + 1);
  const std::size_t box_ny = static_cast<std::size_t>(box.hi.y - box.lo.y + 1);
  const glm::vec3 half(0.5f);
  for (std::size_t t = 0; t < triangles.size() / 3; ++t) {
    const glm::vec3& a = triangles[3 * t];
    const glm::vec3& b = triangles[3 * t + 1];
    const glm::vec3& c = triangles[3 * t + 2];
    int first[3] = {0, 0, 0};
    int last[3] = {0, 0, 0};
    if (!candidate_box(a, b, c, dims, box, first, last)) continue;
    const PreparedTriangle prepared = prepare(a, b, c);
    for (int k = first[2]; k <= last[2]; ++k) {
      for (int j = first[1]; j <= last[1]; ++j) {
        for (int i = first[0]; i <= last[0]; ++i) {
          const std::size_t index = static_cast<std::size_t>(i - box.lo.x) +
                                    box_nx * (static_cast<std::size_t>(j - box.lo.y) +
                                              box_ny * static_cast<std::size_t>(k - box.lo.z));
          if (solid[index] != 0) continue;
          const glm::vec3 centre(static_cast<float>(i) + 0.5f, static_cast<float>(j) + 0.5f,
                                 static_cast<float>(k) + 0.5f);
          if (overlaps(prepared, centre, half)) solid[index] = 1;
        }
      }
    }
  }
  return solid;
}

std::vector<std::uint8_t> voxelize_reference(const Scene& scene, const GridSpec& grid) {
  check_dims(grid.dims, "voxelize");
  return voxelize_box_reference(grid_space_triangles(scene, grid), grid.dims, whole_grid(grid.dims));
}

namespace {
/// The device voxelizer's work is split so that no work-item tests more than this many candidate cells.
constexpr std::uint64_t kVoxelizeCandidatesPerItem = 1024;

/// How many pieces of kVoxelizeCandidatesPerItem candidates each triangle's candidate box has, from the same
/// candidate ranges as the kernel: 0 for triangles with a non-finite vertex or no candidate cell.
std::vector<std::uint64_t> voxelize_piece_counts(const std::vector<glm::vec3>& triangles, const glm::ivec3& dims,
                                                 const CellBox& box) {
  std::vector<std::uint64_t> counts(triangles.size() / 3, 0);
  for (std::size_t t = 0; t < counts.size(); ++t) {
    int first[3] = {0, 0, 0};
    int last[3] = {0, 0, 0};
    if (!candidate_box(triangles[3 * t], triangles[3 * t + 1], triangles[3 * t + 2], dims, box, first, last)) continue;
    std::uint64_t candidates = 1;
    for (int axis = 0; axis < 3; ++axis) candidates *= static_cast<std::uint64_t>(last[axis] - first[axis] + 1);
    counts[t] = (candidates + kVoxelizeCandidatesPerItem - 1) / kVoxelizeCandidatesPerItem;
  }
  return counts;
}

/// (triangle, piece) for every piece of every triangle, in triangle order.
std::vector<cl_uint2> voxelize_pieces(const std::vector<std::uint64_t>& counts, std::uint64_t total) {
  std::vector<cl_uint2> pieces;
  pieces.reserve(static_cast<std::size_t>(total));
  for (std::size_t t = 0; t < counts.size(); ++t) {
    for (std::uint64_t piece = 0; piece < counts[t]; ++piece) {
      pieces.push_back({{static_cast<cl_uint>(t), static_cast<cl_uint>(piece)}});
    }
  }
  return pieces;
}
}  // namespace

std::vector<std::uint8_t> voxelize_box_on_device(Device& device, const std::vector<glm::vec3>& triangles,
                                                 const glm::ivec3& dims, const CellBox& box) {
  check_dims(dims, "voxelize");
  check_box(box, dims, "voxelize");
  const std::size_t cells = box.cell_count();
  const std::size_t triangle_count = triangles.size() / 3;
  if (triangle_count > std::numeric_limits<cl_uint>::max()) {
    throw UsageError("voxelize: " + std::to_string(triangle_count) + " triangles exceed the device voxelizer's " +
                     std::to_string(std::numeric_limits<cl_uint>::max()));
  }
  const std::vector<std::uint64_t> piece_counts = voxelize_piece_counts(triangles, dims, box);
  std::uint64_t piece_total = 0;
  for (const std::uint64_t count : piece_counts) piece_total += count;
  if (piece_total == 0) return std::vector<std::uint8_t>(cells, 0);

  Device::Impl& impl = device.impl();
  const std::uint64_t mask_bytes = cells;
  const std::uint64_t triangle_bytes = static_cast<std::uint64_t>(triangles.size()) * sizeof(glm::vec3);
  const std::uint64_t piece_bytes = piece_total * sizeof(cl_uint2);
  const std::uint64_t total_bytes = mask_bytes + triangle_bytes + piece_bytes;
  const glm::ivec3 extent = box.hi - box.lo + glm::ivec3(1);
  const std::string size = std::to_string(extent.x) + "x" + std::to_string(extent.y) + "x" + std::to_string(extent.z);
  impl.check_allocation("voxelizing: the " + size + " solid mask", mask_bytes, total_bytes);
  impl.check_allocation("voxelizing: the " + std::to_string(triangle_count) + " grid-space triangles", triangle_bytes,
                        total_bytes);
  impl.check_allocation("voxelizing: the " + std::to_string(piece_total) + " pieces of work", piece_bytes, total_bytes);
  const std::vector<cl_uint2> pieces = voxelize_pieces(piece_counts, piece_total);
  const std::string context = "voxelizing " + std::to_string(triangle_count) + " triangles into a " + size + " grid";
  return with_device_errors(context.c_str(), [&] {
    DeviceBuffer<glm::vec3> triangle_buffer(impl, triangles.size(), CL_MEM_READ_ONLY);
    DeviceBuffer<cl_uint2> piece_buffer(impl, pieces.size(), CL_MEM_READ_ONLY);
    DeviceBuffer<std::uint8_t> solid_buffer(impl, cells);
    triangle_buffer.write(impl.queue, triangles);
    piece_buffer.write(impl.queue, pieces);
    solid_buffer.fill(impl.queue, 0);

    cl::Program program =
        impl.program("voxelize.cl", "-DCANDIDATES_PER_ITEM=" + std::to_string(kVoxelizeCandidatesPerItem));
    // The arguments of kernels/voxelize.cl's voxelize, in order.
    TypedKernel<cl::Buffer, cl::Buffer, cl_ulong, cl_int, cl_int, cl_int, cl_int4, cl_int4, cl::Buffer> kernel(
        program, "voxelize");
    const cl_int4 lo{{box.lo.x, box.lo.y, box.lo.z, 0}};
    const cl_int4 hi{{box.hi.x, box.hi.y, box.hi.z, 0}};
    kernel.bind(triangle_buffer.get(), piece_buffer.get(), static_cast<cl_ulong>(pieces.size()), dims.x, dims.y,
                dims.z, lo, hi, solid_buffer.get());
    // Exact global size, implementation-chosen work-group size: valid without non-uniform work-groups.
    impl.enqueue(kernel.get(), cl::NDRange(pieces.size()), cl::NullRange);
    return solid_buffer.read(impl.queue);
  });
}

std::vector<std::uint8_t> voxelize_on_device(Device& device, const Scene& scene, const GridSpec& grid) {
  check_dims(grid.dims, "voxelize");
  return voxelize_box_on_device(device, grid_space_triangles(scene, grid), grid.dims, whole_grid(grid.dims));
}

void fill_interior(std::vector<std::uint8_t>& solid, const glm::ivec3& dims) {
  check_dims(dims, "fill_interior");
  const std::size_t cells =
      static_cast<std::size_t>(dims.x) * static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(dims.z);
  if (solid.size() != cells) {
    throw UsageError("fill_interior: the mask has " + std::to_string(solid.size()) + " cells, the grid " +
                     std::to_string(cells));
  }
  const std::vector<std::uint8_t> outside = cells <= std::numeric_limits<std::uint32_t>::max()
                                                ? reach_from_border<std::uint32_t>(solid, dims)
                                                : reach_from_border<std::size_t>(solid, dims);
  for (std::size_t index = 0; index < cells; ++index) {
    if (solid[index] == 0 && outside[index] == 0) solid[index] = 1;
  }
}

}  // namespace irvol
