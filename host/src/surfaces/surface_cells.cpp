// Surface cells (docs/method.md section 10): find_surface_cells, direct_lights and enclosed_share. The C++
// reference of their direct light is host/src/reference/direct_light_reference.cpp.
#include "irvol/surfaces.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "irvol/error.hpp"
#include "irvol/voxelize.hpp"
#include "surfaces/march.hpp"
#include "surfaces/ray_frame.hpp"
#include "voxelize/candidate_range.hpp"

namespace irvol {
namespace {

using march::check_solid;
using march::check_surfaces;
using march::Occluders;
using march::parallel_ranges;
using march::visible;

/// The six face neighbours in docs/method.md section 3's order: -x, +x, -y, +y, -z, +z.
constexpr int kFaceOffsets[6][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};

/// Bit f set when face neighbour f of cell (i, j, k) lies inside the grid and is not solid.
std::uint8_t open_faces_of(const GridSpec& grid, const std::vector<std::uint8_t>& solid, int i, int j, int k) {
  std::uint8_t bits = 0;
  for (int f = 0; f < 6; ++f) {
    const int a = i + kFaceOffsets[f][0];
    const int b = j + kFaceOffsets[f][1];
    const int c = k + kFaceOffsets[f][2];
    if (grid.inside(a, b, c) && solid[grid.index(a, b, c)] == 0) bits = static_cast<std::uint8_t>(bits | (1u << f));
  }
  return bits;
}

/// The faces in `bits` whose direction lies on the side of the plane that `n` points to.
std::uint8_t open_faces_towards(std::uint8_t bits, const glm::dvec3& n) {
  std::uint8_t out = 0;
  for (int f = 0; f < 6; ++f) {
    const double d = n.x * kFaceOffsets[f][0] + n.y * kFaceOffsets[f][1] + n.z * kFaceOffsets[f][2];
    if (((bits >> f) & 1u) != 0 && d > 0.0) out = static_cast<std::uint8_t>(out | (1u << f));
  }
  return out;
}

/// The sum of the unit directions of the open faces in `bits`.
glm::dvec3 open_direction(std::uint8_t bits) {
  glm::dvec3 sum(0.0);
  for (int f = 0; f < 6; ++f) {
    if ((bits >> f) & 1u) sum += glm::dvec3(kFaceOffsets[f][0], kFaceOffsets[f][1], kFaceOffsets[f][2]);
  }
  return sum;
}

/// The same candidate cells as the voxelizer.
using voxelize::candidate_range;

/// A convex polygon of at most 3 + 6 vertices (each clip plane adds at most one).
struct Polygon {
  glm::dvec3 v[9];
  int count = 0;
};

/// Sutherland-Hodgman against one plane: keeps the part with sign * (p[axis] - plane) >= 0. Points made on the
/// plane get the plane's coordinate exactly.
Polygon clip(const Polygon& in, int axis, double plane, double sign) {
  Polygon out;
  for (int e = 0; e < in.count; ++e) {
    const glm::dvec3& p = in.v[e];
    const glm::dvec3& q = in.v[(e + 1) % in.count];
    const double dp = sign * (p[axis] - plane);
    const double dq = sign * (q[axis] - plane);
    if (dp >= 0.0) out.v[out.count++] = p;
    if ((dp >= 0.0) != (dq >= 0.0)) {
      glm::dvec3 x = p + (q - p) * (dp / (dp - dq));
      x[axis] = plane;
      out.v[out.count++] = x;
    }
  }
  return out;
}

/// Keeps the part of `in` where dot(normal, p) - offset >= 0 (a general plane; `clip` is the axis-aligned one).
Polygon clip_half_space(const Polygon& in, const glm::dvec3& normal, double offset) {
  Polygon out;
  for (int e = 0; e < in.count; ++e) {
    const glm::dvec3& p = in.v[e];
    const glm::dvec3& q = in.v[(e + 1) % in.count];
    const double dp = glm::dot(normal, p) - offset;
    const double dq = glm::dot(normal, q) - offset;
    if (dp >= 0.0) out.v[out.count++] = p;
    if ((dp >= 0.0) != (dq >= 0.0)) out.v[out.count++] = p + (q - p) * (dp / (dp - dq));
  }
  return out;
}

/// Area (signed along `unit_normal`) and area moment of a convex polygon, by a fan from its first vertex.
void polygon_area(const Polygon& poly, const glm::dvec3& unit_normal, double& area, glm::dvec3& moment) {
  area = 0.0;
  moment = glm::dvec3(0.0);
  for (int v = 1; v + 1 < poly.count; ++v) {
    const double fan = 0.5 * glm::dot(glm::cross(poly.v[v] - poly.v[0], poly.v[v + 1] - poly.v[0]), unit_normal);
    area += fan;
    moment += fan * (poly.v[0] + poly.v[v] + poly.v[v + 1]) / 3.0;
  }
}

/// One triangle's piece inside one cell's box (grid space).
struct Piece {
  double area = 0.0;         ///< grid-space area
  glm::dvec3 centroid{0.0};  ///< grid space
  glm::dvec3 normal{0.0};    ///< unit, already turned towards the open faces where double-sided
  double radius = 0.0;       ///< the largest distance of its polygon's corners from the centroid (grid units)
};

/// A triangle in grid space with its unit normal and whether it is one-sided.
struct GridTriangle {
  glm::dvec3 a, b, c;
  glm::dvec3 normal;  ///< unit; zero for a degenerate triangle
  bool one_sided = true;
};

/// Whether one-sided triangles `s` and `t` lie in one plane facing opposite ways: two closed meshes touching (a
/// wall standing on a floor slab), where both faces are buried. Tolerances in grid units.
bool opposite_coplanar(const GridTriangle& s, const GridTriangle& t) {
  if (!s.one_sided || !t.one_sided) return false;
  if (!(glm::dot(s.normal, t.normal) < -1.0 + 1e-9)) return false;
  return std::fabs(glm::dot(s.normal, t.a - s.a)) < 1e-5 && std::fabs(glm::dot(s.normal, t.b - s.a)) < 1e-5 &&
         std::fabs(glm::dot(s.normal, t.c - s.a)) < 1e-5;
}

/// The part of the cell's piece of `t` that `o`, opposite and coplanar, covers: `poly` clipped to inside `o`.
Polygon covered_part(const Polygon& poly, const GridTriangle& o) {
  Polygon out = poly;
  const glm::dvec3 corners[3] = {o.a, o.b, o.c};
  for (int e = 0; e < 3 && out.count > 0; ++e) {
    const glm::dvec3& p = corners[e];
    const glm::dvec3& q = corners[(e + 1) % 3];
    // Inside o: to the left of each edge seen along o's normal (o is counter-clockwise about it).
    const glm::dvec3 inward = glm::cross(o.normal, q - p);
    out = clip_half_space(out, inward, glm::dot(inward, p));
  }
  return out;
}

/// Clips triangle t to the closed box of cell (i, j, k) and takes away the parts that opposite coplanar
/// triangles among `others` (the other triangles overlapping the cell) cover. A piece lying in a face of the box,
/// which the cell shares with the neighbour beyond that face (both are solid, the voxelizer's boxes being closed),
/// belongs to the one of the two on its front side (the side its normal points to), where the open space it faces
/// is. A double-sided piece counts half in each. Either way the pieces of a surface add up to its area.
Piece clip_to_cell(const GridTriangle& t, int i, int j, int k, const std::vector<const GridTriangle*>& others) {
  Polygon poly;
  poly.v[0] = t.a;
  poly.v[1] = t.b;
  poly.v[2] = t.c;
  poly.count = 3;
  const int cell[3] = {i, j, k};
  double weight = 1.0;
  for (int axis = 0; axis < 3 && poly.count > 0; ++axis) {
    const double lo = cell[axis];
    const double hi = lo + 1.0;
    // In the low face the cell lies on the +axis side of the piece, in the high face on the -axis side.
    if (t.a[axis] == lo && t.b[axis] == lo && t.c[axis] == lo) {
      weight = t.one_sided ? (t.normal[axis] > 0.0 ? 1.0 : 0.0) : 0.5;
    } else if (t.a[axis] == hi && t.b[axis] == hi && t.c[axis] == hi) {
      weight = t.one_sided ? (t.normal[axis] < 0.0 ? 1.0 : 0.0) : 0.5;
    }
    poly = clip(poly, axis, lo, 1.0);
    if (poly.count > 0) poly = clip(poly, axis, hi, -1.0);
  }
  Piece piece;
  if (poly.count < 3) return piece;
  double area = 0.0;
  glm::dvec3 moment(0.0);
  polygon_area(poly, t.normal, area, moment);
  if (!(area > 0.0)) return piece;
  // Opposite coplanar triangles of one closed mesh do not overlap one another, so their covered parts add up.
  for (const GridTriangle* o : others) {
    if (o == &t || !opposite_coplanar(t, *o)) continue;
    const Polygon covered = covered_part(poly, *o);
    if (covered.count < 3) continue;
    double covered_area = 0.0;
    glm::dvec3 covered_moment(0.0);
    polygon_area(covered, t.normal, covered_area, covered_moment);
    if (!(covered_area > 0.0)) continue;
    area -= covered_area;
    moment -= covered_moment;
  }
  // Below a millionth of a cell the remainder is rounding.
  if (!(area > 1e-6)) return piece;
  piece.area = weight * area;
  piece.centroid = moment / area;
  piece.normal = t.normal;
  for (int v = 0; v < poly.count; ++v) piece.radius = std::max(piece.radius, glm::length(poly.v[v] - piece.centroid));
  return piece;
}

/// How a surface cell's pieces block the gather's rays (SurfaceCells::occluder_planes) and an edge's two planes, grid
/// space.
struct OccluderShape {
  std::uint8_t planes = 0;
  glm::dvec3 normal[2]{glm::dvec3(0.0), glm::dvec3(0.0)};
  glm::dvec3 point[2]{glm::dvec3(0.0), glm::dvec3(0.0)};
  std::vector<int> group;  ///< an edge's: each piece's face, 0 or 1
};

/// Pieces (their normals as turned) lie on a plane when every point of every piece lies within 2e-4 cells of it (its
/// centroid's distance plus its radius times the sine of its tilt), well inside the march's kPlaneMargin (1e-3), so
/// no ray passes in front of or behind the plane through a piece. One plane: the side's own (its unit normal through
/// its centroid). Else, on a side that is not split, two:
/// the pieces parallel to the first and the rest, each group on its own plane (through its centroid), the planes not
/// opposite, and each group's centroid clearly in front of the other's plane (a concave edge) or behind it (convex):
/// a nearly flat fold (two triangles of a wall not quite in one plane) is an edge too.
OccluderShape occluder_shape(const std::vector<const Piece*>& pieces, const std::vector<glm::dvec3>& normals,
                             const glm::dvec3& unit_normal, const glm::dvec3& centroid, bool normal_valid, bool split) {
  constexpr double kParallel = 1.0 - 1e-9, kOnPlane = 1e-4, kPointsOnPlane = 2e-4;
  OccluderShape shape;
  bool planar = normal_valid;
  for (std::size_t k = 0; k < pieces.size() && planar; ++k) {
    // Every point of the piece: its centroid's distance plus its radius times the sine of its tilt.
    const double cosine = glm::dot(normals[k], unit_normal);
    const double sine = std::sqrt(std::max(0.0, 1.0 - cosine * cosine));
    planar =
        cosine > 0.0 &&
        std::fabs(glm::dot(unit_normal, pieces[k]->centroid - centroid)) + pieces[k]->radius * sine <= kPointsOnPlane;
  }
  if (planar) {
    shape.planes = 1;
    return shape;
  }
  if (split || pieces.empty()) return shape;
  // The two groups: parallel to the first piece, or to the first piece that is not.
  glm::dvec3 group_normal[2] = {normals[0], glm::dvec3(0.0)};
  bool second = false;
  std::vector<int> group(pieces.size(), 0);
  double area[2] = {0.0, 0.0};
  glm::dvec3 moment[2] = {glm::dvec3(0.0), glm::dvec3(0.0)};
  for (std::size_t k = 0; k < pieces.size(); ++k) {
    if (glm::dot(normals[k], group_normal[0]) >= kParallel) {
      group[k] = 0;
    } else if (!second || glm::dot(normals[k], group_normal[1]) >= kParallel) {
      if (!second) group_normal[1] = normals[k];
      second = true;
      group[k] = 1;
    } else {
      return shape;  // a third direction: a corner, a curve
    }
    area[group[k]] += pieces[k]->area;
    moment[group[k]] += pieces[k]->area * pieces[k]->centroid;
  }
  if (!second || !(area[0] > 0.0) || !(area[1] > 0.0)) return shape;
  if (glm::dot(group_normal[0], group_normal[1]) < -0.999) return shape;  // opposite faces: a thin slab
  const glm::dvec3 point[2] = {moment[0] / area[0], moment[1] / area[1]};
  for (std::size_t k = 0; k < pieces.size(); ++k) {
    const int g = group[k];
    if (std::fabs(glm::dot(group_normal[g], pieces[k]->centroid - point[g])) > kOnPlane) return shape;
  }
  const double front_of_0 = glm::dot(group_normal[0], point[1] - point[0]);
  const double front_of_1 = glm::dot(group_normal[1], point[0] - point[1]);
  if (front_of_0 > kOnPlane && front_of_1 > kOnPlane) {
    shape.planes = 2;
  } else if (front_of_0 < -kOnPlane && front_of_1 < -kOnPlane) {
    shape.planes = 3;
  } else {
    return shape;
  }
  for (int g = 0; g < 2; ++g) {
    shape.normal[g] = group_normal[g];
    shape.point[g] = point[g];
  }
  shape.group = std::move(group);
  return shape;
}

/// Two planar faces meeting at an angle below 10 degrees are one surface cell: the mean normal's direct light is then
/// within 0.4 % of the faces' own (1 / cos(5 degrees)), and two nearly parallel sides would share the cell's light.
constexpr double kFoldCosine = 0.984807753012208;  // cos(10 degrees)

struct Candidate {
  std::int32_t cell;
  std::uint32_t triangle;
  bool operator<(const Candidate& o) const { return cell != o.cell ? cell < o.cell : triangle < o.triangle; }
};

/// A piece (index into the candidates) and the surface cell it goes to.
struct Assigned {
  std::int32_t cell;
  std::uint32_t piece;
  bool operator<(const Assigned& o) const { return cell != o.cell ? cell < o.cell : piece < o.piece; }
};

/// The cell coordinates of linear index `index`.
glm::ivec3 cell_coordinates(const GridSpec& grid, std::size_t index) {
  const auto nx = static_cast<std::size_t>(grid.dims.x);
  const auto ny = static_cast<std::size_t>(grid.dims.y);
  return {static_cast<int>(index % nx), static_cast<int>(index / nx % ny), static_cast<int>(index / (nx * ny))};
}

/// The surface cell that takes a piece lying in solid cell `c`, which has no open face neighbour: among the 8
/// cells around `c` in the plane across the piece's dominant normal axis, the solid ones whose face neighbour on
/// the piece's front side along that axis is open (the cells of the same surface beside the edge), the one whose
/// centre lies nearest the piece's centroid; -1 where there is none (a piece inside closed geometry).
std::int32_t host_of(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const glm::ivec3& c,
                     const Piece& piece) {
  int axis = 0;
  for (int a = 1; a < 3; ++a) {
    if (std::fabs(piece.normal[a]) > std::fabs(piece.normal[axis])) axis = a;
  }
  const int u = (axis + 1) % 3;
  const int v = (axis + 2) % 3;
  const int front = piece.normal[axis] > 0.0 ? 1 : -1;
  std::int32_t best = -1;
  double best_distance = std::numeric_limits<double>::infinity();
  for (int dv = -1; dv <= 1; ++dv) {
    for (int du = -1; du <= 1; ++du) {
      if (du == 0 && dv == 0) continue;
      glm::ivec3 h = c;
      h[u] += du;
      h[v] += dv;
      if (!grid.inside(h.x, h.y, h.z) || solid[grid.index(h.x, h.y, h.z)] == 0) continue;
      glm::ivec3 ahead = h;
      ahead[axis] += front;
      if (!grid.inside(ahead.x, ahead.y, ahead.z) || solid[grid.index(ahead.x, ahead.y, ahead.z)] != 0) continue;
      const double eu = piece.centroid[u] - (h[u] + 0.5);
      const double ev = piece.centroid[v] - (h[v] + 0.5);
      const double distance = eu * eu + ev * ev;
      if (distance < best_distance) {
        best_distance = distance;
        best = static_cast<std::int32_t>(grid.index(h.x, h.y, h.z));
      }
    }
  }
  return best;
}

}  // namespace

namespace {

/// find_surface_cells, or with `region` only the surface cells whose cell lies in it.
SurfaceCells surface_cells_of(const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                              const std::vector<CellBox>* region) {
  check_solid(grid, solid, "find_surface_cells");
  // A piece lying in a cell goes to that cell or to one beside it (host_of): a region's surface cells take their
  // pieces from the region grown by a cell.
  const std::vector<CellBox> near = region ? grown_and_merged(*region, 1, grid.dims) : std::vector<CellBox>{};
  if (grid.cell_count() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    throw UsageError("find_surface_cells: the grid's " + std::to_string(grid.cell_count()) +
                     " cells exceed the 32-bit cell indices of SurfaceCells");
  }
  const std::vector<glm::vec3> corners = grid_space_triangles(scene, grid);
  const std::size_t triangle_count = corners.size() / 3;
  std::vector<GridTriangle> triangles(triangle_count);
  for (std::size_t t = 0; t < triangle_count; ++t) {
    GridTriangle& g = triangles[t];
    g.a = glm::dvec3(corners[3 * t]);
    g.b = glm::dvec3(corners[3 * t + 1]);
    g.c = glm::dvec3(corners[3 * t + 2]);
    // The grid is a uniform scale and a translation: the grid-space normal is the world normal.
    const glm::dvec3 cross = glm::cross(g.b - g.a, g.c - g.a);
    const double length = glm::length(cross);
    g.normal = length > 0.0 && std::isfinite(length) ? cross / length : glm::dvec3(0.0);
    const std::uint32_t m = t < scene.triangle_material.size() ? scene.triangle_material[t] : 0xffffffffu;
    g.one_sided = !(m < scene.materials.size() && scene.materials[m].double_sided);
  }

  // Every (solid cell, triangle) pair the triangle's candidate box covers, in (cell, triangle) order: each cell's
  // pieces are then summed in triangle order, whatever the threads do. Solid cells without an open face neighbour
  // count too: along a concave edge (a wall standing on a floor) the strips of the two surfaces nearest the edge
  // lie in such a cell, and go to a surface cell beside it (host_of below).
  std::vector<Candidate> candidates;
  for (std::size_t t = 0; t < triangle_count; ++t) {
    const GridTriangle& g = triangles[t];
    if (g.normal == glm::dvec3(0.0)) continue;  // degenerate or not finite: no area
    int first[3] = {0, 0, 0};
    int last[3] = {0, 0, 0};
    bool any = true;
    for (int axis = 0; axis < 3 && any; ++axis) {
      any = candidate_range(static_cast<float>(std::min({g.a[axis], g.b[axis], g.c[axis]})),
                            static_cast<float>(std::max({g.a[axis], g.b[axis], g.c[axis]})), grid.dims[axis],
                            first[axis], last[axis]);
    }
    if (!any) continue;
    if (region) {
      bool meets = false;
      for (const CellBox& b : near) {
        meets = meets || (first[0] <= b.hi.x && last[0] >= b.lo.x && first[1] <= b.hi.y && last[1] >= b.lo.y &&
                          first[2] <= b.hi.z && last[2] >= b.lo.z);
      }
      if (!meets) continue;
    }
    for (int k = first[2]; k <= last[2]; ++k) {
      for (int j = first[1]; j <= last[1]; ++j) {
        for (int i = first[0]; i <= last[0]; ++i) {
          const std::size_t index = grid.index(i, j, k);
          if (solid[index] == 0) continue;
          if (region && !in_boxes(near, i, j, k)) continue;
          candidates.push_back({static_cast<std::int32_t>(index), static_cast<std::uint32_t>(t)});
        }
      }
    }
  }
  std::sort(candidates.begin(), candidates.end());
  // first_of[p]: the first candidate of p's cell.
  std::vector<std::size_t> first_of(candidates.size());
  for (std::size_t p = 0; p < candidates.size(); ++p) {
    first_of[p] = p > 0 && candidates[p - 1].cell == candidates[p].cell ? first_of[p - 1] : p;
  }

  std::vector<Piece> pieces(candidates.size());
  parallel_ranges(candidates.size(), [&](std::size_t first, std::size_t last) {
    std::vector<const GridTriangle*> others;
    for (std::size_t p = first; p < last; ++p) {
      const auto cell = static_cast<std::size_t>(candidates[p].cell);
      others.clear();
      for (std::size_t q = first_of[p]; q < candidates.size() && candidates[q].cell == candidates[p].cell; ++q) {
        others.push_back(&triangles[candidates[q].triangle]);
      }
      const glm::ivec3 c = cell_coordinates(grid, cell);
      pieces[p] = clip_to_cell(triangles[candidates[p].triangle], c.x, c.y, c.z, others);
    }
  });

  // Each piece's surface cell: its own where that has an open face neighbour, else the one host_of picks (or
  // none: a piece inside closed geometry).
  std::vector<Assigned> kept;
  for (std::size_t p = 0; p < candidates.size(); ++p) {
    const Piece& piece = pieces[p];
    if (!(piece.area > 0.0)) continue;
    const glm::ivec3 c = cell_coordinates(grid, static_cast<std::size_t>(candidates[p].cell));
    std::int32_t cell = candidates[p].cell;
    if (open_faces_of(grid, solid, c.x, c.y, c.z) == 0) {
      cell = host_of(grid, solid, c, piece);
      if (cell < 0) continue;
    }
    if (region) {
      const glm::ivec3 h = cell_coordinates(grid, static_cast<std::size_t>(cell));
      if (!in_boxes(*region, h.x, h.y, h.z)) continue;
    }
    kept.push_back({cell, static_cast<std::uint32_t>(p)});
  }
  // In (surface cell, piece) order, which is (surface cell, own cell, triangle) order: deterministic.
  std::sort(kept.begin(), kept.end());

  SurfaceCells out;
  const double world_area = static_cast<double>(grid.cell_size) * static_cast<double>(grid.cell_size);
  /// One side's sums over its pieces.
  struct Side {
    double area = 0.0, double_sided_area = 0.0;
    glm::dvec3 albedo{0.0}, emission{0.0}, normal{0.0}, centroid{0.0};
    // Each piece's, its normal as turned.
    std::vector<const Piece*> pieces;
    std::vector<glm::dvec3> normals, bases, emits;
    std::vector<bool> two_sided;
    void add(const Piece& piece, const glm::dvec3& n, const glm::dvec3& base, const glm::dvec3& emit, bool two) {
      pieces.push_back(&piece);
      normals.push_back(n);
      bases.push_back(base);
      emits.push_back(emit);
      two_sided.push_back(two);
      area += piece.area;
      if (two) double_sided_area += piece.area;
      albedo += piece.area * base;
      emission += piece.area * emit;
      normal += piece.area * n;
      centroid += piece.area * piece.centroid;
    }
  };
  for (std::size_t q0 = 0; q0 < kept.size();) {
    const std::int32_t cell = kept[q0].cell;
    std::size_t q1 = q0;
    while (q1 < kept.size() && kept[q1].cell == cell) ++q1;
    const glm::ivec3 h = cell_coordinates(grid, static_cast<std::size_t>(cell));
    const std::uint8_t open = open_faces_of(grid, solid, h.x, h.y, h.z);
    const glm::dvec3 open_sum = open_direction(open);
    // Whether open face neighbours lie on both sides of the plane of normal n.
    const auto open_on_both_sides = [&](const glm::dvec3& n) {
      return open_faces_towards(open, n) != 0 && open_faces_towards(open, -n) != 0;
    };
    // A double-sided surface with open space on both sides (a sheet, a thin wall of a double-sided model) is two
    // surfaces, as in radiosity: the cell then has two sides, split across the first such piece's plane (its
    // normal r), each with the pieces that face its way, and the sheet's pieces on both.
    glm::dvec3 r(0.0);
    for (std::size_t q = q0; q < q1; ++q) {
      const std::size_t p = kept[q].piece;
      if (!triangles[candidates[p].triangle].one_sided && open_on_both_sides(pieces[p].normal)) {
        r = pieces[p].normal;
        break;
      }
    }
    const bool split = r != glm::dvec3(0.0);
    Side sides[2];
    for (std::size_t q = q0; q < q1; ++q) {
      const std::size_t p = kept[q].piece;
      const Piece& piece = pieces[p];
      const std::size_t t = candidates[p].triangle;
      const std::uint32_t m = t < scene.triangle_material.size() ? scene.triangle_material[t] : 0xffffffffu;
      // A triangle without a valid material reflects as white and emits nothing (the loader never makes one).
      const glm::dvec3 base = m < scene.materials.size() ? glm::dvec3(scene.materials[m].base_color) : glm::dvec3(1.0);
      const glm::dvec3 emit = m < scene.materials.size() ? glm::dvec3(scene.materials[m].emission) : glm::dvec3(0.0);
      const bool two_sided = !triangles[t].one_sided;
      glm::dvec3 n = piece.normal;
      if (split && two_sided && open_on_both_sides(n)) {
        if (glm::dot(n, r) < 0.0) n = -n;
        sides[0].add(piece, n, base, emit, false);
        sides[1].add(piece, -n, base, emit, false);
        continue;
      }
      // A double-sided piece faces the cell's open neighbours.
      if (two_sided && glm::dot(n, open_sum) < 0.0) n = -n;
      sides[split && glm::dot(n, r) < 0.0 ? 1 : 0].add(piece, n, base, emit, two_sided && !split);
    }
    for (int side = 0; side < (split ? 2 : 1); ++side) {
      const Side& sum = sides[side];
      if (!(sum.area > 0.0)) continue;  // triangles only touching the box
      // A side of a split cell is open towards the faces on its side of the plane.
      const std::uint8_t side_open = split ? open_faces_towards(open, side == 0 ? r : -r) : open;
      const double normal_length = glm::length(sum.normal);
      glm::dvec3 unit_normal;
      if (normal_length > 1e-6 * sum.area) {
        unit_normal = sum.normal / normal_length;
      } else {
        // Opposite pieces cancel (a thin double-sided sheet folded on itself): face the open neighbours instead,
        // or the first open face where those cancel too.
        const glm::dvec3 o = open_direction(side_open);
        const double o_length = glm::length(o);
        int f = 0;
        while (f < 5 && ((side_open >> f) & 1u) == 0) ++f;
        unit_normal =
            o_length > 0.0 ? o / o_length : glm::dvec3(kFaceOffsets[f][0], kFaceOffsets[f][1], kFaceOffsets[f][2]);
      }
      const OccluderShape shape = occluder_shape(sum.pieces, sum.normals, unit_normal, sum.centroid / sum.area,
                                                 normal_length > 1e-6 * sum.area, split);
      const auto push = [&](const Side& entry, const glm::dvec3& n) {
        out.cells.push_back(cell);
        out.albedo.emplace_back(entry.albedo / entry.area);
        out.emission.emplace_back(entry.emission / entry.area);
        out.normal.emplace_back(n);
        out.position.push_back(grid.grid_to_world_point(glm::vec3(entry.centroid / entry.area)));
        out.area.push_back(static_cast<float>(entry.area * world_area));
        out.double_sided.push_back(entry.double_sided_area > 0.5 * entry.area ? 1 : 0);
        out.open_faces.push_back(side_open);
        out.occluder_planes.push_back(shape.planes);
        for (std::size_t k = 0; k < 2; ++k) {
          out.edge_normal.emplace_back(shape.normal[k]);
          out.edge_position.push_back(shape.planes >= 2 ? grid.grid_to_world_point(glm::vec3(shape.point[k]))
                                                        : glm::vec3(0.0f));
        }
      };
      if (shape.planes < 2 || glm::dot(shape.normal[0], shape.normal[1]) > kFoldCosine) {
        push(sum, unit_normal);
        continue;
      }
      // An edge of two planar faces is two surfaces, one per face: each its own light, normal and colour, as radiosity
      // has them, instead of one mean surface whose halfway normal takes light from both sides. A fold flatter than
      // kFoldCosine stays one (two triangles of a wall not quite in one plane).
      Side faces[2];
      for (std::size_t k = 0; k < sum.pieces.size(); ++k) {
        faces[shape.group[k]].add(*sum.pieces[k], sum.normals[k], sum.bases[k], sum.emits[k], sum.two_sided[k]);
      }
      for (int g = 0; g < 2; ++g) push(faces[g], shape.normal[g]);
    }
    q0 = q1;
  }
  return out;
}

}  // namespace

SurfaceCells find_surface_cells(const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid) {
  return surface_cells_of(scene, grid, solid, nullptr);
}

SurfaceCells find_surface_cells_in(const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                   const std::vector<CellBox>& region) {
  return surface_cells_of(scene, grid, solid, &region);
}

void SurfaceCells::append(const SurfaceCells& from, std::size_t s) {
  cells.push_back(from.cells[s]);
  albedo.push_back(from.albedo[s]);
  emission.push_back(from.emission[s]);
  normal.push_back(from.normal[s]);
  position.push_back(from.position[s]);
  area.push_back(from.area[s]);
  double_sided.push_back(from.double_sided[s]);
  open_faces.push_back(from.open_faces[s]);
  occluder_planes.push_back(from.occluder_planes[s]);
  for (std::size_t k = 0; k < 2; ++k) {
    edge_normal.push_back(from.edge_normal[2 * s + k]);
    edge_position.push_back(from.edge_position[2 * s + k]);
  }
}

namespace {

bool same_entry(const SurfaceCells& a, std::size_t s, const SurfaceCells& b, std::size_t t) {
  return a.cells[s] == b.cells[t] && a.albedo[s] == b.albedo[t] && a.emission[s] == b.emission[t] &&
         a.normal[s] == b.normal[t] && a.position[s] == b.position[t] && a.area[s] == b.area[t] &&
         a.double_sided[s] == b.double_sided[t] && a.open_faces[s] == b.open_faces[t] &&
         a.occluder_planes[s] == b.occluder_planes[t] && a.edge_normal[2 * s] == b.edge_normal[2 * t] &&
         a.edge_normal[2 * s + 1] == b.edge_normal[2 * t + 1] && a.edge_position[2 * s] == b.edge_position[2 * t] &&
         a.edge_position[2 * s + 1] == b.edge_position[2 * t + 1];
}

}  // namespace

SurfaceCellsUpdate update_surface_cells(const Scene& scene, const GridSpec& grid,
                                        const std::vector<std::uint8_t>& solid, const SurfaceCells& previous,
                                        const std::vector<CellBox>& region) {
  check_surfaces(previous, "update_surface_cells");
  const SurfaceCells inside = find_surface_cells_in(scene, grid, solid, region);
  const auto in_region = [&](std::int32_t cell) {
    const glm::ivec3 c = cell_coordinates(grid, static_cast<std::size_t>(cell));
    return in_boxes(region, c.x, c.y, c.z);
  };
  SurfaceCellsUpdate out;
  std::size_t p = 0;  // next entry of `previous`
  std::size_t q = 0;  // next entry of `inside`
  while (p < previous.size() || q < inside.size()) {
    // The previous entries outside the region stay; those inside give way to `inside`'s, matched by cell and side.
    if (p < previous.size() && !in_region(previous.cells[p]) &&
        (q >= inside.size() || previous.cells[p] < inside.cells[q])) {
      out.previous.push_back(static_cast<std::int32_t>(p));
      out.cells.append(previous, p++);
      continue;
    }
    if (p < previous.size() && in_region(previous.cells[p]) &&
        (q >= inside.size() || previous.cells[p] < inside.cells[q])) {
      ++out.changed;  // gone
      ++p;
      continue;
    }
    // inside.cells[q] <= previous.cells[p] (or no previous entry left): the cell's sides, in order.
    const std::int32_t cell = inside.cells[q];
    std::size_t p_end = p;
    while (p_end < previous.size() && previous.cells[p_end] == cell) ++p_end;
    std::size_t side = 0;
    for (; q < inside.size() && inside.cells[q] == cell; ++q, ++side) {
      const std::size_t match = p + side;
      const bool matched = match < p_end;
      out.previous.push_back(matched ? static_cast<std::int32_t>(match) : -1);
      if (!matched || !same_entry(inside, q, previous, match)) ++out.changed;
      out.cells.append(inside, q);
    }
    if (p_end - p > side) out.changed += p_end - p - side;  // sides gone
    p = p_end;
  }
  return out;
}

std::vector<Light> direct_lights(const Scene& scene, const GridSpec& grid) {
  std::vector<Light> lights = scene.lights;
  if (has_emissive_surfaces(scene)) {
    // Pieces of two cells, or of 1/32 of the scene's diagonal in fine grids: the direct light's cost grows with
    // pieces x surface cells, and pieces of that size are already far smaller than the distances they light.
    const float diagonal = glm::length(scene.bounds().extent());
    const std::vector<Light> emitters = emitter_lights(scene, std::max(2.0f * grid.cell_size, diagonal / 32.0f));
    lights.insert(lights.end(), emitters.begin(), emitters.end());
  }
  return lights;
}

std::vector<float> enclosed_share(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                  const SurfaceCells& surfaces, int rays) {
  // Every solid cell a ray enters holds a surface it meets; the sub-cell planes, which sharpen shadows, would let
  // rays slip between the cells of an edge.
  DirectLightOptions options;
  options.sub_cell_occluders = false;
  check_solid(grid, solid, "enclosed_share");
  check_surfaces(surfaces, "enclosed_share");
  if (rays < 1) throw UsageError("enclosed_share: at least one ray per surface cell");
  const std::size_t count = surfaces.size();
  std::vector<float> out(count, 0.0f);
  // The gather volume's surface rays (cosine-distributed, the same frame and start).
  const std::vector<glm::vec3> local = cosine_ray_directions(rays);
  const Occluders march(grid, solid, surfaces);
  const float infinity = std::numeric_limits<float>::infinity();
  parallel_ranges(count, [&](std::size_t first, std::size_t last) {
    for (std::size_t s = first; s < last; ++s) {
      const surfaces::Frame f = surfaces::ray_frame(grid, solid, surfaces, s);
      int enclosed = 0;
      for (const glm::vec3& d : local) {
        const glm::vec3 dir = surfaces::frame_direction(f, d);
        if (!visible(grid.dims, march.map.data(), march.planes, options.sub_cell_occluders, f.start, dir, -1,
                     infinity)) {
          ++enclosed;
        }
      }
      out[s] = static_cast<float>(enclosed) / static_cast<float>(rays);
    }
  });
  return out;
}

}  // namespace irvol
