// The march through the grid that the direct light, the enclosed share and the gather volume share, on the
// host: kernels/march.clh operation for operation (the same float operations in the same order, no FMA
// contraction on either side). Change both or neither.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include "irvol/error.hpp"
#include "irvol/grid.hpp"
#include "irvol/surfaces.hpp"
#include "surfaces/direct_light_impl.hpp"

namespace irvol::march {

/// Runs body(first, last) over [0, count) split into contiguous ranges, one thread each.
template <class Body>
void parallel_ranges(std::size_t count, Body&& body) {
  const unsigned hardware = std::thread::hardware_concurrency();
  const std::size_t threads =
      std::min<std::size_t>(hardware == 0 ? 1 : hardware, std::max<std::size_t>(1, count / 256));
  if (threads <= 1) {
    body(std::size_t(0), count);
    return;
  }
  std::vector<std::thread> pool;
  for (std::size_t t = 0; t < threads; ++t) {
    pool.emplace_back([&, t] { body(count * t / threads, count * (t + 1) / threads); });
  }
  for (std::thread& th : pool) th.join();
}

/// Whether surface cell s's cell holds another surface cell (two sides of a sheet; surface cells in cell order).
inline bool cell_has_two_sides(const SurfaceCells& surfaces, std::size_t s) {
  return (s > 0 && surfaces.cells[s - 1] == surfaces.cells[s]) ||
         (s + 1 < surfaces.size() && surfaces.cells[s + 1] == surfaces.cells[s]);
}

inline void check_solid(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const char* what) {
  if (solid.size() != grid.cell_count()) {
    throw UsageError(std::string(what) + ": the solid mask has " + std::to_string(solid.size()) + " cells, the grid " +
                     std::to_string(grid.cell_count()));
  }
}

inline void check_surfaces(const SurfaceCells& s, const char* what) {
  const std::size_t n = s.cells.size();
  if (s.albedo.size() != n || s.emission.size() != n || s.normal.size() != n || s.position.size() != n ||
      s.area.size() != n || s.double_sided.size() != n || s.open_faces.size() != n || s.occluder_planes.size() != n ||
      s.edge_normal.size() != 2 * n || s.edge_position.size() != 2 * n) {
    throw UsageError(std::string(what) + ": the surface cells' arrays differ in length");
  }
}

/// One axis of the march: the cell coordinate, its step (-1, 0, +1), the reciprocal of the direction and the ray
/// parameter at the next boundary. A direction component below kTinyDirection counts as zero, so that no
/// reciprocal overflows and devices that flush denormals march the same ray.
struct Axis {
  int c;
  int step;
  float inv;
  float t_max;
};
constexpr float kTinyDirection = 1e-30f;

inline Axis axis_start(float s, float d) {
  Axis a;
  a.c = static_cast<int>(std::floor(s));
  a.step = d > kTinyDirection ? 1 : (d < -kTinyDirection ? -1 : 0);
  a.inv = a.step != 0 ? 1.0f / d : 0.0f;
  a.t_max = a.step != 0 ? (static_cast<float>(a.step > 0 ? a.c + 1 : a.c) - s) * a.inv
                        : std::numeric_limits<float>::infinity();
  return a;
}

/// Steps axis `a` into its next cell; false when that leaves [0, n).
inline bool axis_step(Axis& a, float s, int n) {
  a.c += a.step;
  a.t_max = (static_cast<float>(a.step > 0 ? a.c + 1 : a.c) - s) * a.inv;
  return a.c >= 0 && a.c < n;
}

/// The planes of the surface cells, as visible() tests them (direct::shadow_plane): unit normal and grid-space point
/// per surface cell.
struct Planes {
  const glm::vec3* normal;
  const glm::vec3* point;
};

/// What first_hit() tests at a surface cell: its SurfaceCells::occluder_planes, plane a (its own, or an edge's
/// first face's) and b (an edge's second face's), unit normals and grid-space points, and whether its cell holds two
/// sides.
struct HitPlanes {
  const std::uint8_t* kind;
  const glm::vec3* normal_a;
  const glm::vec3* point_a;
  const glm::vec3* normal_b;
  const glm::vec3* point_b;
  const std::uint8_t* two_sides;
};

/// Surface cell s's planes as first_hit() tests them: a (its own, or an edge's first face's) and b (an edge's second
/// face's; zero otherwise), unit normals and grid-space points.
struct CellHitPlanes {
  glm::vec3 normal_a, point_a;
  glm::vec3 normal_b{0.0f}, point_b{0.0f};
};
inline CellHitPlanes hit_planes_of(const GridSpec& grid, const SurfaceCells& surfaces, std::size_t s) {
  if (surfaces.occluder_planes[s] < 2) return {surfaces.normal[s], direct::plane_point(grid, surfaces, s)};
  return {surfaces.edge_normal[2 * s], grid.world_to_grid(surfaces.edge_position[2 * s]),
          surfaces.edge_normal[2 * s + 1], grid.world_to_grid(surfaces.edge_position[2 * s + 1])};
}

/// What the marches need of the grid and the surface cells: occluder_map, each surface cell's plane (visible()), and
/// first_hit()'s planes.
struct Occluders {
  /// `planar_only`: occluder_map's, true for first_hit.
  Occluders(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
            bool planar_only = false)
      : map(direct::occluder_map(grid, solid, surfaces, planar_only)),
        normals(surfaces.size()),
        points(surfaces.size()),
        normal_a(surfaces.size()),
        point_a(surfaces.size()),
        normal_b(surfaces.size()),
        point_b(surfaces.size()),
        two_sides(surfaces.size(), 0) {
    for (std::size_t s = 0; s < surfaces.size(); ++s) {
      const direct::ShadowPlane shadow = direct::shadow_plane(grid, surfaces, s);
      normals[s] = shadow.normal;
      points[s] = shadow.point;
      const CellHitPlanes h = hit_planes_of(grid, surfaces, s);
      normal_a[s] = h.normal_a;
      point_a[s] = h.point_a;
      normal_b[s] = h.normal_b;
      point_b[s] = h.point_b;
      two_sides[s] = cell_has_two_sides(surfaces, s) ? 1 : 0;
    }
    planes = Planes{normals.data(), points.data()};
    hit_planes = HitPlanes{surfaces.occluder_planes.data(),
                           normal_a.data(),
                           point_a.data(),
                           normal_b.data(),
                           point_b.data(),
                           two_sides.data()};
  }
  Occluders(const Occluders&) = delete;  // `planes` and `hit_planes` point into the vectors
  Occluders& operator=(const Occluders&) = delete;
  std::vector<std::int32_t> map;
  std::vector<glm::vec3> normals, points;  // visible()'s: direct::shadow_plane
  std::vector<glm::vec3> normal_a, point_a, normal_b, point_b;
  std::vector<std::uint8_t> two_sides;
  Planes planes{nullptr, nullptr};
  HitPlanes hit_planes{nullptr, nullptr, nullptr, nullptr, nullptr, nullptr};
};

/// The signed distances from the plane through p along unit normal n of the ends of the ray's piece from t_in to
/// t_out, dot(n, start + dir t - p), as (a, b).
inline glm::vec2 segment_distances(const glm::vec3& n, const glm::vec3& p, const glm::vec3& start, const glm::vec3& dir,
                                   float t_in, float t_out) {
  const float ax = start.x + dir.x * t_in - p.x;
  const float ay = start.y + dir.y * t_in - p.y;
  const float az = start.z + dir.z * t_in - p.z;
  const float bx = start.x + dir.x * t_out - p.x;
  const float by = start.y + dir.y * t_out - p.y;
  const float bz = start.z + dir.z * t_out - p.z;
  return glm::vec2(n.x * ax + n.y * ay + n.z * az, n.x * bx + n.y * by + n.z * bz);
}

/// Whether some point of the ray's piece lies within `m` of, or behind, both planes whose signed distances at its
/// ends are e and f: the piece's parameters u in [0, 1] where each is at most m, intersected. NaN: true.
inline bool behind_both(const glm::vec2& e, const glm::vec2& f, float m) {
  if (!(e.x == e.x && e.y == e.y && f.x == f.x && f.y == f.y)) return true;
  float lo = 0.0f, hi = 1.0f;
  for (const glm::vec2& d : {e, f}) {
    if (d.x <= m && d.y <= m) continue;
    if (d.x > m && d.y > m) return false;
    const float u = (m - d.x) / (d.y - d.x);
    if (d.x <= m) {
      hi = u < hi ? u : hi;
    } else {
      lo = u > lo ? u : lo;
    }
  }
  return lo <= hi;
}

/// first_hit's test at surface cell o (kernels/march.clh's blocks_first_hit): whether the ray's piece from t_in to
/// t_out meets what its planes bound. One plane: unless wholly in front of it (beyond kPlaneMargin), or for a cell of
/// two sides wholly on one side; behind a one-sided cell's plane lies what it bounds: a ray there crossed the surface
/// where the planes of neighbouring cells of a curved surface do not meet. A concave edge: unless wholly in front of
/// both planes. A convex edge: where some point of it lies behind both (within the margin). NaN blocks.
inline bool blocks_first_hit(const HitPlanes& planes, std::int32_t o, const glm::vec3& start, const glm::vec3& dir,
                             float t_in, float t_out) {
  const float m = direct::kPlaneMargin;
  const int kind = planes.kind[o];
  const glm::vec2 e = segment_distances(planes.normal_a[o], planes.point_a[o], start, dir, t_in, t_out);
  if (kind == 1) return !((e.x > m && e.y > m) || (planes.two_sides[o] != 0 && e.x < -m && e.y < -m));
  const glm::vec2 f = segment_distances(planes.normal_b[o], planes.point_b[o], start, dir, t_in, t_out);
  if (kind == 2) return !(e.x > m && e.y > m && f.x > m && f.y > m);
  return behind_both(e, f, m);
}

/// Whether a ray starting at `start` in the cell of a surface cell of SurfaceCells::occluder_planes `kind` and planes
/// `h` may pass surface cells by their planes: on a one-plane surface cell, or in front of an edge's planes (concave:
/// both, convex: either, beyond kPlaneMargin: in the open space beside the edge). Elsewhere in a solid cell (a start
/// that found no open cell in a corner's shell) it may lie behind another surface's plane. NaN: false.
inline bool starts_in_front_of(int kind, const CellHitPlanes& h, const glm::vec3& start) {
  if (kind == 1) return true;
  if (kind != 2 && kind != 3) return false;
  const float m = direct::kPlaneMargin;
  const float e = h.normal_a.x * (start.x - h.point_a.x) + h.normal_a.y * (start.y - h.point_a.y) +
                  h.normal_a.z * (start.z - h.point_a.z);
  const float f = h.normal_b.x * (start.x - h.point_b.x) + h.normal_b.y * (start.y - h.point_b.y) +
                  h.normal_b.z * (start.z - h.point_b.z);
  return kind == 2 ? (e > m && f > m) : (e > m || f > m);
}

/// starts_in_front_of for the cell of occluder map entry o (false for a solid cell without a surface cell).
inline bool starts_in_front(const HitPlanes& planes, std::int32_t o, const glm::vec3& start) {
  if (o < 0) return false;
  return starts_in_front_of(planes.kind[o],
                            {planes.normal_a[o], planes.point_a[o], planes.normal_b[o], planes.point_b[o]}, start);
}

/// Whether the ray's piece from t_in to t_out crosses surface cell o's plane (or comes within kPlaneMargin of
/// it): the signed distances of its two ends are not both beyond the margin on one side. NaN blocks.
inline bool crosses_plane(const Planes& planes, std::int32_t o, const glm::vec3& start, const glm::vec3& dir,
                          float t_in, float t_out) {
  const glm::vec2 d = segment_distances(planes.normal[o], planes.point[o], start, dir, t_in, t_out);
  const float m = direct::kPlaneMargin;
  return !((d.x > m && d.y > m) || (d.x < -m && d.y < -m));
}

/// Amanatides-Woo march in grid space from `start` along `dir` (end - start for a segment, ending at t = 1;
/// the direction towards a directional light, never ending: `t_end` infinite). Visible when it leaves the grid,
/// reaches the end cell or passes the segment's end before meeting a blocking cell; the start and end cells
/// never block. A solid cell without a surface blocks; a surface cell blocks where the ray's piece inside it,
/// from the t it enters at to the nearest boundary ahead (or the segment's end), crosses its plane, or, with
/// `sub_cell` false, always. Mirrored operation for operation in kernels/march.clh's visible().
inline bool visible(const glm::ivec3& dims, const std::int32_t* occluders, const Planes& planes, bool sub_cell,
                    const glm::vec3& start, const glm::vec3& dir, std::int64_t end_index, float t_end) {
  // Outside the grid (or not a number): nothing can block.
  if (!(start.x >= 0.0f && start.x < static_cast<float>(dims.x))) return true;
  if (!(start.y >= 0.0f && start.y < static_cast<float>(dims.y))) return true;
  if (!(start.z >= 0.0f && start.z < static_cast<float>(dims.z))) return true;
  Axis x = axis_start(start.x, dir.x);
  Axis y = axis_start(start.y, dir.y);
  Axis z = axis_start(start.z, dir.z);
  // The linear index of the current cell, kept up to date step by step (inside the grid it names the cell).
  const std::int64_t stride_y = dims.x;
  const std::int64_t stride_z = static_cast<std::int64_t>(dims.x) * dims.y;
  std::int64_t index = x.c + stride_y * y.c + stride_z * z.c;
  if (index == end_index) return true;
  // A ray leaves the grid after at most nx + ny + nz steps.
  const int max_steps = dims.x + dims.y + dims.z;
  for (int n = 0; n < max_steps; ++n) {
    // The nearest boundary; ties go to x, then y (a ray through an edge or corner steps one axis at a time).
    // The segment ends in this cell when that boundary lies beyond t_end (also: no boundary ahead at all).
    // t_in: where the ray enters the next cell.
    float t_in;
    if (x.t_max <= y.t_max && x.t_max <= z.t_max) {
      if (x.t_max > t_end) return true;
      t_in = x.t_max;
      if (!axis_step(x, start.x, dims.x)) return true;
      index += x.step;
    } else if (y.t_max <= z.t_max) {
      if (y.t_max > t_end) return true;
      t_in = y.t_max;
      if (!axis_step(y, start.y, dims.y)) return true;
      index += y.step * stride_y;
    } else {
      if (z.t_max > t_end) return true;
      t_in = z.t_max;
      if (!axis_step(z, start.z, dims.z)) return true;
      index += z.step * stride_z;
    }
    if (index == end_index) return true;
    const std::int32_t o = occluders[index];
    if (o == direct::kOpenCell) continue;
    if (o < 0 || !sub_cell) return false;
    // Where the ray leaves the cell: the nearest boundary ahead (finite: the axis just stepped has one), or the
    // segment's end within it.
    float t_out = x.t_max < y.t_max ? x.t_max : y.t_max;
    t_out = z.t_max < t_out ? z.t_max : t_out;
    t_out = t_end < t_out ? t_end : t_out;
    if (crosses_plane(planes, o, start, dir, t_in, t_out)) return false;
  }
  return true;
}

/// The linear index of the cell holding grid point p, or -1 (no cell) where p lies outside the grid.
inline std::int64_t cell_index_of(const glm::ivec3& dims, const glm::vec3& p) {
  for (int a = 0; a < 3; ++a) {
    if (!(p[a] >= 0.0f && p[a] < static_cast<float>(dims[a]))) return -1;
  }
  return static_cast<std::int64_t>(std::floor(p.x)) +
         static_cast<std::int64_t>(dims.x) *
             (static_cast<std::int64_t>(std::floor(p.y)) +
              static_cast<std::int64_t>(dims.y) * static_cast<std::int64_t>(std::floor(p.z)));
}

/// The march of visible() from `start` along `dir`, never ending (the start cell never blocks): a surface cell the
/// occluder map names blocks where blocks_first_hit() says, with the ray's piece inside it from the t it enters at to
/// the nearest boundary ahead; every other solid cell always; and every solid cell where the ray starts in a solid
/// cell but not in front of its planes (starts_in_front); a start in an edge's cell ends there where the ray's piece in
/// that cell meets the edge's planes (the edge's other face). The linear index of the first blocking cell, or -1 where the
/// ray leaves the grid first (or starts outside it); `passed`: the last surface cell the ray passed before it (the
/// start cell where that is one; -1: none). Mirrored in kernels/march.clh's first_hit(), which reads the solid mask
/// before the map (nonzero exactly where the map is not kOpenCell), and first_hit_clear(), which jumps through open
/// space to the same cell.
inline std::int64_t first_hit(const glm::ivec3& dims, const std::int32_t* occluders, const HitPlanes& planes,
                              const glm::vec3& start, const glm::vec3& dir, std::int64_t& passed) {
  passed = -1;
  if (!(start.x >= 0.0f && start.x < static_cast<float>(dims.x))) return -1;
  if (!(start.y >= 0.0f && start.y < static_cast<float>(dims.y))) return -1;
  if (!(start.z >= 0.0f && start.z < static_cast<float>(dims.z))) return -1;
  Axis x = axis_start(start.x, dir.x);
  Axis y = axis_start(start.y, dir.y);
  Axis z = axis_start(start.z, dir.z);
  const std::int64_t stride_y = dims.x;
  const std::int64_t stride_z = static_cast<std::int64_t>(dims.x) * dims.y;
  std::int64_t index = x.c + stride_y * y.c + stride_z * z.c;
  const bool sub_cell = occluders[index] == direct::kOpenCell || starts_in_front(planes, occluders[index], start);
  if (occluders[index] >= 0) passed = index;  // a start on a surface has passed it
  // A start beside an edge (in its cell, in front of its planes) may meet the edge's other face in the start cell.
  if (sub_cell && occluders[index] >= 0 && planes.kind[occluders[index]] >= 2) {
    float t_out = x.t_max < y.t_max ? x.t_max : y.t_max;
    t_out = z.t_max < t_out ? z.t_max : t_out;
    if (blocks_first_hit(planes, occluders[index], start, dir, 0.0f, t_out)) return index;
  }
  const int max_steps = dims.x + dims.y + dims.z;
  for (int n = 0; n < max_steps; ++n) {
    float t_in;
    if (x.t_max <= y.t_max && x.t_max <= z.t_max) {
      t_in = x.t_max;
      if (!axis_step(x, start.x, dims.x)) return -1;
      index += x.step;
    } else if (y.t_max <= z.t_max) {
      t_in = y.t_max;
      if (!axis_step(y, start.y, dims.y)) return -1;
      index += y.step * stride_y;
    } else {
      t_in = z.t_max;
      if (!axis_step(z, start.z, dims.z)) return -1;
      index += z.step * stride_z;
    }
    const std::int32_t o = occluders[index];
    if (o == direct::kOpenCell) continue;
    if (o < 0 || !sub_cell) return index;
    float t_out = x.t_max < y.t_max ? x.t_max : y.t_max;
    t_out = z.t_max < t_out ? z.t_max : t_out;
    if (blocks_first_hit(planes, o, start, dir, t_in, t_out)) return index;
    passed = index;
  }
  return -1;
}

}  // namespace irvol::march
