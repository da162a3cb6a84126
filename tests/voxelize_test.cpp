// Voxelization (docs/method.md section 2): the overlap test, the CPU reference, the device kernel, the flood fill.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <deque>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "irvol/device.hpp"
#include "irvol/error.hpp"
#include "irvol/grid.hpp"
#include "irvol/scene.hpp"
#include "irvol/voxelize.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

using Triangle = std::array<glm::vec3, 3>;
using Mask = std::vector<std::uint8_t>;

const glm::vec3 kUnitCentre(0.5f);
const glm::vec3 kUnitHalf(0.5f);

/// The overlap test against the unit cell [0,1]^3.
bool overlaps_unit_cell(const Triangle& t) { return triangle_box_overlap(t.data(), kUnitCentre, kUnitHalf); }

/// A scene of the given triangles (world = grid space when used with identity_grid).
Scene make_scene(const std::vector<Triangle>& triangles) {
  Scene scene;
  scene.name = "test";
  scene.materials.push_back({"default", glm::vec3(1.0f)});
  for (const Triangle& t : triangles) {
    for (const glm::vec3& v : t) {
      scene.indices.push_back(static_cast<std::uint32_t>(scene.positions.size()));
      scene.positions.push_back(v);
    }
    scene.triangle_material.push_back(0);
  }
  return scene;
}

/// A grid whose grid space is world space: cell (i,j,k) is the world box [i,i+1] x [j,j+1] x [k,k+1].
GridSpec identity_grid(const glm::ivec3& dims) {
  GridSpec grid;
  grid.dims = dims;
  grid.cell_size = 1.0f;
  grid.grid_to_world = glm::mat4(1.0f);
  return grid;
}

/// The triangles of the closed box [lo, hi] (two per face); without the +z face when `open_top_z`.
std::vector<Triangle> box_triangles(const glm::vec3& lo, const glm::vec3& hi, bool open_top_z = false) {
  auto corner = [&](int c) { return glm::vec3((c & 1) ? hi.x : lo.x, (c & 2) ? hi.y : lo.y, (c & 4) ? hi.z : lo.z); };
  const int faces[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  std::vector<Triangle> out;
  for (int f = 0; f < 6; ++f) {
    if (open_top_z && f == 5) continue;
    const int* q = faces[f];
    out.push_back({corner(q[0]), corner(q[1]), corner(q[2])});
    out.push_back({corner(q[0]), corner(q[2]), corner(q[3])});
  }
  return out;
}

std::size_t count_solid(const Mask& mask) { return static_cast<std::size_t>(std::count(mask.begin(), mask.end(), 1)); }

/// Index of the first differing byte, or -1; reported on failure so a mismatch names its cell.
long first_difference(const Mask& a, const Mask& b) {
  if (a.size() != b.size()) return 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a[i] != b[i]) return static_cast<long>(i);
  }
  return -1;
}

// ---------------------------------------------------------------------------------------------------------
// An independent overlap oracle: clip the triangle (as a polygon, degenerate ones included) against the six
// slabs of the box in double precision; the intersection is empty exactly when nothing survives.

using Polygon = std::vector<glm::dvec3>;

/// Keeps the part of `poly` with coordinate `axis` on the inner side of `limit` (<= when upper, else >=).
Polygon clip(const Polygon& poly, int axis, double limit, bool upper) {
  Polygon out;
  const std::size_t n = poly.size();
  for (std::size_t i = 0; i < n; ++i) {
    const glm::dvec3& p = poly[i];
    const glm::dvec3& q = poly[(i + 1) % n];
    const double dp = upper ? limit - p[axis] : p[axis] - limit;
    const double dq = upper ? limit - q[axis] : q[axis] - limit;
    if (dp >= 0.0) out.push_back(p);
    if ((dp >= 0.0) != (dq >= 0.0)) out.push_back(p + (q - p) * (dp / (dp - dq)));
  }
  return out;
}

/// Does the triangle meet the box [centre - half - grow, centre + half + grow]?
bool clip_oracle(const Triangle& t, const glm::vec3& centre, const glm::vec3& half, double grow) {
  Polygon poly{glm::dvec3(t[0]), glm::dvec3(t[1]), glm::dvec3(t[2])};
  for (int axis = 0; axis < 3 && !poly.empty(); ++axis) {
    poly = clip(poly, axis, double(centre[axis]) + double(half[axis]) + grow, true);
    poly = clip(poly, axis, double(centre[axis]) - double(half[axis]) - grow, false);
  }
  return !poly.empty();
}

// ---------------------------------------------------------------------------------------------------------
// Analytic cases against the unit cell [0,1]^3.

TEST(TriangleBoxOverlap, TriangleInsideAndFarAway) {
  EXPECT_TRUE(overlaps_unit_cell({{{0.2f, 0.2f, 0.2f}, {0.8f, 0.3f, 0.4f}, {0.4f, 0.7f, 0.9f}}}));
  EXPECT_FALSE(overlaps_unit_cell({{{5.0f, 5.0f, 5.0f}, {6.0f, 5.0f, 5.0f}, {5.0f, 6.0f, 5.0f}}}));
}

TEST(TriangleBoxOverlap, TouchingAFaceOverlaps) {
  // In the face plane x = 1, inside the face.
  EXPECT_TRUE(overlaps_unit_cell({{{1.0f, 0.2f, 0.2f}, {1.0f, 0.8f, 0.3f}, {1.0f, 0.4f, 0.9f}}}));
  // Reaching the face with one vertex only.
  EXPECT_TRUE(overlaps_unit_cell({{{1.0f, 0.5f, 0.5f}, {2.0f, 0.0f, 0.0f}, {2.0f, 1.0f, 1.0f}}}));
  // 1e-3 beyond the face.
  EXPECT_FALSE(overlaps_unit_cell({{{1.001f, 0.2f, 0.2f}, {1.001f, 0.8f, 0.3f}, {1.001f, 0.4f, 0.9f}}}));
  EXPECT_FALSE(overlaps_unit_cell({{{1.001f, 0.5f, 0.5f}, {2.0f, 0.0f, 0.0f}, {2.0f, 1.0f, 1.0f}}}));
  // In the face plane but beside the face.
  EXPECT_FALSE(overlaps_unit_cell({{{1.0f, 2.0f, 2.0f}, {1.0f, 3.0f, 2.0f}, {1.0f, 2.0f, 3.0f}}}));
}

TEST(TriangleBoxOverlap, TouchingAnEdgeOverlaps) {
  // In the plane x + y = 2, which meets the cell only along its edge x = y = 1.
  EXPECT_TRUE(overlaps_unit_cell({{{2.0f, 0.0f, 0.5f}, {0.0f, 2.0f, 0.5f}, {1.0f, 1.0f, 5.0f}}}));
  EXPECT_FALSE(overlaps_unit_cell({{{2.001f, 0.001f, 0.5f}, {0.001f, 2.001f, 0.5f}, {1.001f, 1.001f, 5.0f}}}));
}

TEST(TriangleBoxOverlap, TouchingOnlyACornerOverlaps) {
  // The plane x + y + z = 3 meets the cell only at its corner (1,1,1), the triangle's centroid.
  EXPECT_TRUE(overlaps_unit_cell({{{3.0f, 0.0f, 0.0f}, {0.0f, 3.0f, 0.0f}, {0.0f, 0.0f, 3.0f}}}));
  EXPECT_FALSE(overlaps_unit_cell({{{3.003f, 0.0f, 0.0f}, {0.0f, 3.003f, 0.0f}, {0.0f, 0.0f, 3.003f}}}));
  // A vertex exactly on the corner, the rest outside.
  EXPECT_TRUE(overlaps_unit_cell({{{1.0f, 1.0f, 1.0f}, {2.0f, 1.5f, 1.2f}, {1.3f, 2.0f, 1.7f}}}));
}

TEST(TriangleBoxOverlap, OnlyAnEdgeAxisSeparates) {
  // In the plane z = 0.5 through the cell, bounding boxes overlapping: only the axis (edge x z) of the long edge
  // on the line x + y = c can tell. c = 2 touches the cell's edge; c = 2.1 passes it by.
  EXPECT_TRUE(overlaps_unit_cell({{{-0.5f, 2.5f, 0.5f}, {2.5f, -0.5f, 0.5f}, {3.0f, 3.0f, 0.5f}}}));
  EXPECT_FALSE(overlaps_unit_cell({{{-0.5f, 2.6f, 0.5f}, {2.6f, -0.5f, 0.5f}, {3.0f, 3.0f, 0.5f}}}));
  // The same, tilted out of the plane z = 0.5.
  EXPECT_FALSE(overlaps_unit_cell({{{-0.5f, 2.6f, 0.2f}, {2.6f, -0.5f, 0.8f}, {3.0f, 3.0f, 0.6f}}}));
}

TEST(TriangleBoxOverlap, BigTriangleContainingTheBoxInItsPlane) {
  EXPECT_TRUE(overlaps_unit_cell({{{-100.0f, -100.0f, 0.5f}, {100.0f, -100.0f, 0.5f}, {0.0f, 100.0f, 0.5f}}}));
  EXPECT_TRUE(overlaps_unit_cell({{{-100.0f, -100.0f, 0.0f}, {100.0f, -100.0f, 0.0f}, {0.0f, 100.0f, 0.0f}}}));
  EXPECT_FALSE(
      overlaps_unit_cell({{{-100.0f, -100.0f, -0.001f}, {100.0f, -100.0f, -0.001f}, {0.0f, 100.0f, -0.001f}}}));
  // Tilted, vertices far outside, centroid at the cell's centre.
  EXPECT_TRUE(overlaps_unit_cell({{{-50.0f, -50.0f, -20.0f}, {50.0f, -50.0f, 10.0f}, {1.5f, 101.5f, 11.5f}}}));
  // Bounding box around the cell, plane beside it: with n = (-3300, -985, 11000), n.x is -5750 on the plane
  // and -4285 .. 11000 over the cell.
  EXPECT_FALSE(overlaps_unit_cell({{{-50.0f, -50.0f, -20.0f}, {50.0f, -50.0f, 10.0f}, {0.5f, 60.0f, 5.0f}}}));
}

TEST(TriangleBoxOverlap, DegenerateSegments) {
  // Segments (one vertex repeated, or three collinear points) through the cell.
  EXPECT_TRUE(overlaps_unit_cell({{{-1.0f, 0.5f, 0.5f}, {2.0f, 0.5f, 0.5f}, {2.0f, 0.5f, 0.5f}}}));
  EXPECT_TRUE(overlaps_unit_cell({{{-1.0f, -1.0f, -1.0f}, {2.0f, 2.0f, 2.0f}, {0.5f, 0.5f, 0.5f}}}));
  // Along an edge of the cell, and touching one edge from outside.
  EXPECT_TRUE(overlaps_unit_cell({{{-1.0f, 1.0f, 1.0f}, {2.0f, 1.0f, 1.0f}, {-1.0f, 1.0f, 1.0f}}}));
  EXPECT_TRUE(overlaps_unit_cell({{{0.0f, 2.0f, 0.5f}, {2.0f, 0.0f, 0.5f}, {1.0f, 1.0f, 0.5f}}}));
  // Passing by: the segment on x + y = 2.1 misses the cell although its bounding box overlaps it.
  EXPECT_FALSE(overlaps_unit_cell({{{0.0f, 2.1f, 0.5f}, {2.1f, 0.0f, 0.5f}, {1.05f, 1.05f, 0.5f}}}));
  EXPECT_FALSE(overlaps_unit_cell({{{0.0f, 2.1f, 0.5f}, {2.1f, 0.0f, 0.5f}, {2.1f, 0.0f, 0.5f}}}));
  EXPECT_FALSE(overlaps_unit_cell({{{-1.0f, 1.001f, 1.0f}, {2.0f, 1.001f, 1.0f}, {2.0f, 1.001f, 1.0f}}}));
}

TEST(TriangleBoxOverlap, DegeneratePoints) {
  const glm::vec3 inside(0.3f, 0.6f, 0.9f);
  EXPECT_TRUE(overlaps_unit_cell({{inside, inside, inside}}));
  const glm::vec3 corner(1.0f, 1.0f, 1.0f);
  EXPECT_TRUE(overlaps_unit_cell({{corner, corner, corner}}));
  const glm::vec3 outside(1.001f, 0.5f, 0.5f);
  EXPECT_FALSE(overlaps_unit_cell({{outside, outside, outside}}));
  const glm::vec3 diagonal(1.001f, 1.001f, 1.001f);
  EXPECT_FALSE(overlaps_unit_cell({{diagonal, diagonal, diagonal}}));
}

TEST(TriangleBoxOverlap, GeneralBoxes) {
  // Box [8,12] x [-5.5,-4.5] x [2,4].
  const glm::vec3 centre(10.0f, -5.0f, 3.0f);
  const glm::vec3 half(2.0f, 0.5f, 1.0f);
  const Triangle on_top{{{9.0f, -4.5f, 2.5f}, {20.0f, -4.5f, 2.5f}, {9.0f, -4.5f, 30.0f}}};
  EXPECT_TRUE(triangle_box_overlap(on_top.data(), centre, half));
  const Triangle above{{{9.0f, -4.49f, 2.5f}, {20.0f, -4.49f, 2.5f}, {9.0f, -4.49f, 30.0f}}};
  EXPECT_FALSE(triangle_box_overlap(above.data(), centre, half));
  // Corner (12, -4.5, 4) on the plane x + y + z = 11.5 spanned by this triangle (centroid at the corner).
  const Triangle corner_plane{
      {{12.0f + 3.0f, -4.5f, 4.0f - 3.0f}, {12.0f - 3.0f, -4.5f + 3.0f, 4.0f}, {12.0f, -4.5f - 3.0f, 4.0f + 3.0f}}};
  EXPECT_TRUE(triangle_box_overlap(corner_plane.data(), centre, half));
}

TEST(TriangleBoxOverlap, AgreesWithAClippingOracleOnRandomTriangles) {
  std::mt19937 rng(20240611);
  std::uniform_real_distribution<float> coordinate(-1.5f, 2.5f);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  const double margin = 1e-4;
  int decided = 0, overlapping = 0, separate = 0;
  const int trials = 20000;
  for (int trial = 0; trial < trials; ++trial) {
    Triangle t;
    for (glm::vec3& v : t) v = {coordinate(rng), coordinate(rng), coordinate(rng)};
    switch (trial % 5) {
      case 1:
        t[2] = t[1];
        break;  // segment
      case 2:
        t[2] = t[0] + (t[1] - t[0]) * unit(rng);
        break;  // collinear
      case 3:
        t[1] = t[0];
        t[2] = t[0];
        break;  // point
      case 4:
        for (glm::vec3& v : t) v = glm::round(v * 2.0f) * 0.5f;
        break;  // on half-cell planes
      default:
        break;
    }
    const bool sat = overlaps_unit_cell(t);
    const bool surely_in = clip_oracle(t, kUnitCentre, kUnitHalf, -margin);
    const bool maybe_in = clip_oracle(t, kUnitCentre, kUnitHalf, margin);
    if (surely_in) {
      EXPECT_TRUE(sat) << "trial " << trial;
    }
    if (!maybe_in) {
      EXPECT_FALSE(sat) << "trial " << trial;
    }
    if (surely_in == maybe_in) {
      ++decided;
      (sat ? overlapping : separate) += 1;
    }
  }
  // The oracle decides nearly every case, and both outcomes occur often.
  EXPECT_GT(decided, trials * 9 / 10);
  EXPECT_GT(overlapping, trials / 10);
  EXPECT_GT(separate, trials / 10);
}

// ---------------------------------------------------------------------------------------------------------
// The CPU reference voxelizer.

/// Brute force: test every cell of the grid.
Mask voxelize_brute_force(const std::vector<Triangle>& triangles, const glm::ivec3& dims) {
  const GridSpec grid = identity_grid(dims);
  Mask mask(grid.cell_count(), 0);
  for (int k = 0; k < dims.z; ++k) {
    for (int j = 0; j < dims.y; ++j) {
      for (int i = 0; i < dims.x; ++i) {
        const glm::vec3 centre = glm::vec3(i, j, k) + 0.5f;
        for (const Triangle& t : triangles) {
          if (triangle_box_overlap(t.data(), centre, glm::vec3(0.5f))) mask[grid.index(i, j, k)] = 1;
        }
      }
    }
  }
  return mask;
}

TEST(VoxelizeReference, AxisAlignedTriangleOnACellFaceMarksBothSides) {
  const glm::ivec3 dims(6, 6, 6);
  // In the plane x = 3, spanning y and z over [1.2, 2.8]: cells x = 2 and x = 3, y and z in {1, 2}.
  const std::vector<Triangle> square{{{{3.0f, 1.2f, 1.2f}, {3.0f, 2.8f, 1.2f}, {3.0f, 2.8f, 2.8f}}},
                                     {{{3.0f, 1.2f, 1.2f}, {3.0f, 2.8f, 2.8f}, {3.0f, 1.2f, 2.8f}}}};
  const GridSpec grid = identity_grid(dims);
  const Mask mask = voxelize_reference(make_scene(square), grid);
  EXPECT_EQ(count_solid(mask), 8u);
  for (int i : {2, 3}) {
    for (int j : {1, 2}) {
      for (int k : {1, 2}) EXPECT_EQ(mask[grid.index(i, j, k)], 1) << i << "," << j << "," << k;
    }
  }
  // Also exactly on y = 1 and z = 1 (integer corners everywhere): the unit square [2,3] x [1,2] at z = 1
  // touches 3 x 3 cells in x, y and 2 in z.
  const std::vector<Triangle> integer_square{{{{2.0f, 1.0f, 1.0f}, {3.0f, 1.0f, 1.0f}, {3.0f, 2.0f, 1.0f}}},
                                             {{{2.0f, 1.0f, 1.0f}, {3.0f, 2.0f, 1.0f}, {2.0f, 2.0f, 1.0f}}}};
  const Mask integer_mask = voxelize_reference(make_scene(integer_square), grid);
  EXPECT_EQ(count_solid(integer_mask), 18u);
  EXPECT_EQ(integer_mask, voxelize_brute_force(integer_square, dims));
}

TEST(VoxelizeReference, MatchesBruteForceForSingleTriangles) {
  const glm::ivec3 dims(7, 6, 5);
  std::vector<Triangle> cases{
      {{{0.3f, 0.4f, 0.2f}, {6.6f, 2.5f, 1.1f}, {2.2f, 5.7f, 4.4f}}},    // big, oblique
      {{{3.0f, 2.0f, 1.0f}, {5.0f, 2.0f, 1.0f}, {3.0f, 4.0f, 3.0f}}},    // integer vertices
      {{{-2.0f, -1.0f, 2.5f}, {3.5f, 1.5f, 2.5f}, {1.0f, 9.0f, 2.5f}}},  // partly outside the grid
      {{{0.0f, 0.5f, 0.5f}, {0.0f, 5.5f, 0.5f}, {0.0f, 0.5f, 4.5f}}},    // on the grid's face x = 0
      {{{7.0f, 0.5f, 0.5f}, {7.0f, 5.5f, 0.5f}, {7.0f, 0.5f, 4.5f}}},    // on the grid's face x = 7
      {{{1.0f, 1.0f, 1.0f}, {6.0f, 5.0f, 4.0f}, {1.0f, 1.0f, 1.0f}}},    // segment between lattice points
      {{{2.0f, 3.0f, 4.0f}, {2.0f, 3.0f, 4.0f}, {2.0f, 3.0f, 4.0f}}},    // point on a lattice corner
      {{{2.5f, 2.5f, 2.5f}, {2.5f, 2.5f, 2.5f}, {2.5f, 2.5f, 2.5f}}},    // point at a cell centre
  };
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> x(-1.0f, 8.0f), y(-1.0f, 7.0f), z(-1.0f, 6.0f);
  for (int n = 0; n < 40; ++n) {
    cases.push_back({{{x(rng), y(rng), z(rng)}, {x(rng), y(rng), z(rng)}, {x(rng), y(rng), z(rng)}}});
  }
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const Mask mask = voxelize_reference(make_scene({cases[c]}), identity_grid(dims));
    EXPECT_EQ(first_difference(mask, voxelize_brute_force({cases[c]}, dims)), -1) << "case " << c;
  }
  // Known counts: a point on a lattice corner touches 8 cells, at a centre 1; a triangle on the grid's outer
  // face marks only the layer inside.
  EXPECT_EQ(count_solid(voxelize_reference(make_scene({cases[6]}), identity_grid(dims))), 8u);
  EXPECT_EQ(count_solid(voxelize_reference(make_scene({cases[7]}), identity_grid(dims))), 1u);
  for (std::size_t c : {3u, 4u}) {
    const Mask on_face = voxelize_reference(make_scene({cases[c]}), identity_grid(dims));
    const int layer = c == 3 ? 0 : dims.x - 1;
    EXPECT_GT(count_solid(on_face), 10u);
    for (std::size_t index = 0; index < on_face.size(); ++index) {
      if (on_face[index] != 0) {
        EXPECT_EQ(static_cast<int>(index % 7), layer) << "case " << c;
      }
    }
  }
}

TEST(VoxelizeReference, TrianglesOutsideTheGridMarkNothing) {
  const std::vector<Triangle> outside{
      {{{-3.0f, 1.0f, 1.0f}, {-1.5f, 2.0f, 1.0f}, {-2.0f, 1.0f, 3.0f}}},
      {{{1.0f, 9.0f, 1.0f}, {2.0f, 9.0f, 1.0f}, {1.0f, 12.0f, 1.0f}}},
      {{{1.0f, 1.0f, 4.001f}, {2.0f, 1.0f, 5.0f}, {1.0f, 3.0f, 4.5f}}},
      {{{NAN, 1.0f, 1.0f}, {2.0f, 1.0f, 1.0f}, {1.0f, 3.0f, 1.0f}}},  // non-finite: skipped
  };
  const Mask mask = voxelize_reference(make_scene(outside), identity_grid({4, 4, 4}));
  EXPECT_EQ(count_solid(mask), 0u);
  EXPECT_EQ(count_solid(voxelize_reference(make_scene({}), identity_grid({4, 4, 4}))), 0u);
  EXPECT_THROW(voxelize_reference(make_scene({}), identity_grid({0, 4, 4})), UsageError);
  EXPECT_THROW(voxelize_reference(make_scene({}), identity_grid({(1 << 24) + 1, 1, 1})), UsageError);
}

TEST(VoxelizeReference, GridSpaceTrianglesAreTheVerticesThroughWorldToGrid) {
  const Scene scene = builtin_scene("cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 64, 1);
  const std::vector<glm::vec3> g = grid_space_triangles(scene, grid);
  ASSERT_EQ(g.size(), scene.indices.size());
  for (std::size_t i = 0; i < g.size(); ++i) {
    EXPECT_EQ(g[i], grid.world_to_grid(scene.positions[scene.indices[i]])) << i;
  }
}

TEST(VoxelizeReference, CornellFloorIsSolidAndTheLightCellIsNot) {
  const Scene scene = builtin_scene("cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 64, 1);
  const Mask mask = voxelize_reference(scene, grid);
  ASSERT_EQ(mask.size(), grid.cell_count());
  // The floor (y = 0) lies in the layer just above the padding.
  const glm::vec3 floor_g = grid.world_to_grid({0.0f, 0.0f, 0.0f});
  const int floor_layer = static_cast<int>(std::floor(floor_g.y));
  EXPECT_EQ(floor_layer, 1);
  int floor_cells = 0;
  for (int k = 0; k < grid.dims.z; ++k) {
    for (int i = 0; i < grid.dims.x; ++i) {
      // Cells whose centre is over the floor quad (x up to 549.6 everywhere, z 0 .. 559.2).
      const glm::vec3 w =
          grid.grid_to_world_point({static_cast<float>(i) + 0.5f, floor_g.y, static_cast<float>(k) + 0.5f});
      if (w.x < 0.0f || w.x > 549.6f || w.z < 0.0f || w.z > 559.2f) continue;
      EXPECT_EQ(mask[grid.index(i, floor_layer, k)], 1) << i << "," << k;
      ++floor_cells;
    }
  }
  EXPECT_GT(floor_cells, 60 * 60);
  // The old stand-in point light's place, 8.8 mm under the light quad, is open.
  const glm::ivec3 light_cell(glm::floor(grid.world_to_grid({278.0f, 540.0f, 279.5f})));
  ASSERT_TRUE(grid.inside(light_cell.x, light_cell.y, light_cell.z));
  EXPECT_EQ(mask[grid.index(light_cell.x, light_cell.y, light_cell.z)], 0);
  // The box is open towards -z, so its air reaches the border and the flood fill leaves it alone; the blocks
  // (four sides and a top, closed below by the floor) get filled.
  const glm::ivec3 room_centre(glm::floor(grid.world_to_grid({150.0f, 450.0f, 279.6f})));
  EXPECT_EQ(mask[grid.index(room_centre.x, room_centre.y, room_centre.z)], 0);
  Mask filled = mask;
  fill_interior(filled, grid.dims);
  EXPECT_EQ(filled[grid.index(light_cell.x, light_cell.y, light_cell.z)], 0);
  const glm::ivec3 inside_tall_block(glm::floor(grid.world_to_grid({368.5f, 165.0f, 351.5f})));
  EXPECT_EQ(mask[grid.index(inside_tall_block.x, inside_tall_block.y, inside_tall_block.z)], 0);
  EXPECT_EQ(filled[grid.index(inside_tall_block.x, inside_tall_block.y, inside_tall_block.z)], 1);
}

TEST(VoxelizeReference, BuiltinScenesLeaveThePaddingEmpty) {
  for (const std::string& name : builtin_scene_names()) {
    const Scene scene = builtin_scene(name);
    std::vector<std::pair<GridSpec, int>> grids;  // with their padding
    for (int resolution : {16, 20, 32, 63, 64, 100, 128}) grids.push_back({fit_grid(scene.bounds(), resolution, 1), 1});
    grids.push_back({fit_grid_dims(scene.bounds(), {37, 29, 41}, 1), 1});
    grids.push_back({fit_grid(scene.bounds(), 40, 3), 3});
    for (const auto& [grid, padding] : grids) {
      const Mask mask = voxelize_reference(scene, grid);
      std::size_t in_padding = 0, solid = 0;
      for (int k = 0; k < grid.dims.z; ++k) {
        for (int j = 0; j < grid.dims.y; ++j) {
          for (int i = 0; i < grid.dims.x; ++i) {
            const glm::ivec3 c(i, j, k);
            const bool pad = glm::any(glm::lessThan(c, glm::ivec3(padding))) ||
                             glm::any(glm::greaterThanEqual(c, grid.dims - padding));
            const bool is_solid = mask[grid.index(i, j, k)] != 0;
            in_padding += pad && is_solid;
            solid += is_solid;
          }
        }
      }
      EXPECT_EQ(in_padding, 0u) << name << " " << grid.dims.x << "x" << grid.dims.y << "x" << grid.dims.z;
      EXPECT_GT(solid, 0u);
    }
  }
}

/// Cells of the 6-connected non-solid region containing `start` (breadth first).
Mask reachable_from(const Mask& solid, const GridSpec& grid, const glm::ivec3& start) {
  Mask seen(solid.size(), 0);
  std::deque<glm::ivec3> queue{start};
  seen[grid.index(start.x, start.y, start.z)] = 1;
  const glm::ivec3 steps[6] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  while (!queue.empty()) {
    const glm::ivec3 c = queue.front();
    queue.pop_front();
    for (const glm::ivec3& s : steps) {
      const glm::ivec3 n = c + s;
      if (!grid.inside(n.x, n.y, n.z)) continue;
      const std::size_t index = grid.index(n.x, n.y, n.z);
      if (solid[index] != 0 || seen[index] != 0) continue;
      seen[index] = 1;
      queue.push_back(n);
    }
  }
  return seen;
}

TEST(VoxelizeReference, CorridorLightsShareOneAirSpaceButNoStraightLine) {
  const Scene scene = builtin_scene("corridor");
  const GridSpec grid = fit_grid(scene.bounds(), 64, 1);
  const Mask mask = voxelize_reference(scene, grid);
  std::vector<glm::ivec3> cells;
  for (const Light& light : scene.lights) {
    const glm::ivec3 c(glm::floor(grid.world_to_grid(light.position)));
    ASSERT_TRUE(grid.inside(c.x, c.y, c.z)) << light.name;
    EXPECT_EQ(mask[grid.index(c.x, c.y, c.z)], 0) << light.name;
    cells.push_back(c);
  }
  // All three lights are in one connected air space, sealed from the outside (the padding).
  const Mask air = reachable_from(mask, grid, cells[0]);
  for (const glm::ivec3& c : cells) EXPECT_EQ(air[grid.index(c.x, c.y, c.z)], 1);
  EXPECT_EQ(air[grid.index(0, 0, 0)], 0);
  // The straight segment between the lights crosses a wall: light must turn a corner.
  for (std::size_t a = 0; a < cells.size(); ++a) {
    for (std::size_t b = a + 1; b < cells.size(); ++b) {
      bool blocked = false;
      for (int s = 0; s <= 200; ++s) {
        const float t = static_cast<float>(s) / 200.0f;
        const glm::vec3 p = glm::mix(scene.lights[a].position, scene.lights[b].position, t);
        const glm::ivec3 c(glm::floor(grid.world_to_grid(p)));
        blocked = blocked || mask[grid.index(c.x, c.y, c.z)] != 0;
      }
      EXPECT_TRUE(blocked) << scene.lights[a].name << " sees " << scene.lights[b].name;
    }
  }
  // The building is closed, so the optional flood fill would fill the air too (why it is off by default).
  Mask filled = mask;
  fill_interior(filled, grid.dims);
  EXPECT_EQ(filled[grid.index(cells[0].x, cells[0].y, cells[0].z)], 1);
}

// ---------------------------------------------------------------------------------------------------------
// Flood fill.

TEST(FillInterior, ClosedBoxIsFilledOpenBoxIsNot) {
  const GridSpec grid = identity_grid({10, 11, 12});
  const glm::vec3 lo(2.5f), hi(7.5f);
  Mask closed = voxelize_reference(make_scene(box_triangles(lo, hi)), grid);
  // The hull: cells 2..7 on every axis, hollow 3..6 inside.
  EXPECT_EQ(count_solid(closed), 6u * 6u * 6u - 4u * 4u * 4u);
  EXPECT_EQ(closed[grid.index(4, 4, 4)], 0);
  fill_interior(closed, grid.dims);
  EXPECT_EQ(count_solid(closed), 6u * 6u * 6u);
  for (int k = 0; k < 12; ++k) {
    for (int j = 0; j < 11; ++j) {
      for (int i = 0; i < 10; ++i) {
        const bool in_box = i >= 2 && i <= 7 && j >= 2 && j <= 7 && k >= 2 && k <= 7;
        EXPECT_EQ(closed[grid.index(i, j, k)], in_box ? 1 : 0) << i << "," << j << "," << k;
      }
    }
  }
  // Without its +z face the box is open: nothing changes.
  const Mask open = voxelize_reference(make_scene(box_triangles(lo, hi, true)), grid);
  Mask open_filled = open;
  fill_interior(open_filled, grid.dims);
  EXPECT_EQ(open_filled, open);
  EXPECT_EQ(open_filled[grid.index(4, 4, 4)], 0);
}

TEST(FillInterior, MatchesABreadthFirstSearchOnRandomMasks) {
  std::mt19937 rng(4242);
  for (const glm::ivec3& dims : {glm::ivec3(20, 17, 13), glm::ivec3(1, 9, 9), glm::ivec3(33, 2, 5)}) {
    for (float density : {0.3f, 0.45f, 0.6f}) {
      const GridSpec grid = identity_grid(dims);
      std::bernoulli_distribution solid_cell(density);
      Mask mask(grid.cell_count());
      for (std::uint8_t& m : mask) m = solid_cell(rng) ? 1 : 0;
      // Expected: every non-solid cell not reachable from a non-solid border cell becomes solid.
      Mask outside(mask.size(), 0);
      for (int k = 0; k < dims.z; ++k) {
        for (int j = 0; j < dims.y; ++j) {
          for (int i = 0; i < dims.x; ++i) {
            const bool border = i == 0 || j == 0 || k == 0 || i == dims.x - 1 || j == dims.y - 1 || k == dims.z - 1;
            const std::size_t index = grid.index(i, j, k);
            if (!border || mask[index] != 0 || outside[index] != 0) continue;
            const Mask reached = reachable_from(mask, grid, {i, j, k});
            for (std::size_t c = 0; c < mask.size(); ++c) outside[c] = outside[c] | reached[c];
          }
        }
      }
      Mask expected = mask;
      std::size_t enclosed = 0;
      for (std::size_t c = 0; c < mask.size(); ++c) {
        if (mask[c] == 0 && outside[c] == 0) {
          expected[c] = 1;
          ++enclosed;
        }
      }
      fill_interior(mask, dims);
      EXPECT_EQ(first_difference(mask, expected), -1) << dims.x << "x" << dims.y << "x" << dims.z << " " << density;
      if (dims == glm::ivec3(20, 17, 13) && density == 0.45f) {
        EXPECT_GT(enclosed, 10u);
      }
    }
  }
}

TEST(FillInterior, BorderCellsAreOutsideAndSizesMustMatch) {
  // A 3x3x3 grid whose only non-solid cells are the centre (enclosed) and one corner (on the border).
  Mask mask(27, 1);
  mask[13] = 0;
  mask[0] = 0;
  fill_interior(mask, {3, 3, 3});
  EXPECT_EQ(mask[13], 1);
  EXPECT_EQ(mask[0], 0);
  // A long enclosed region (a 1-cell tube of 200 000 cells) fills without recursion.
  const glm::ivec3 dims(200002, 3, 3);
  Mask tube(static_cast<std::size_t>(dims.x) * 9u, 1);
  for (int i = 1; i < dims.x - 1; ++i) tube[static_cast<std::size_t>(i) + static_cast<std::size_t>(dims.x) * 4u] = 0;
  fill_interior(tube, dims);
  EXPECT_EQ(count_solid(tube), tube.size());
  Mask wrong(26, 0);
  EXPECT_THROW(fill_interior(wrong, {3, 3, 3}), UsageError);
}

// ---------------------------------------------------------------------------------------------------------
// The device voxelizer against the reference, byte for byte.

void expect_device_matches(Device& device, const Scene& scene, const GridSpec& grid, const std::string& what) {
  SCOPED_TRACE(what + " on " + device.info().name);
  const Mask reference = voxelize_reference(scene, grid);
  const Mask on_device = voxelize_on_device(device, scene, grid);
  ASSERT_EQ(on_device.size(), reference.size());
  EXPECT_EQ(first_difference(on_device, reference), -1);
  EXPECT_EQ(count_solid(on_device), count_solid(reference));
}

IRVOL_DEVICE_TEST_SUITE(VoxelizeOnDevice);

TEST_P(VoxelizeOnDevice, MatchesReferenceOnBuiltinScenes) {
  {
    Device& device = device_under_test();
    for (const std::string& name : builtin_scene_names()) {
      const Scene scene = builtin_scene(name);
      const GridSpec grid64 = fit_grid(scene.bounds(), 64, 1);
      EXPECT_GT(count_solid(voxelize_reference(scene, grid64)), grid64.cell_count() / 20);
      expect_device_matches(device, scene, grid64, name + " at resolution 64");
      expect_device_matches(device, scene, fit_grid_dims(scene.bounds(), {37, 29, 41}, 1), name + " at 37x29x41");
    }
  }
}

/// Triangles whose centroid is a cell corner in exact arithmetic, so that for the cells on whose corner the
/// plane rests the overlap decision is made by rounding alone: any difference in float operations between the
/// CPU and the device (contraction into FMA, reordering) shows up here first.
std::vector<Triangle> near_tie_triangles(const glm::ivec3& dims, int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> x(1, dims.x - 1), y(1, dims.y - 1), z(1, dims.z - 1);
  std::uniform_real_distribution<float> offset(-2.5f, 2.5f);
  std::vector<Triangle> out;
  for (int n = 0; n < count; ++n) {
    const glm::vec3 corner(static_cast<float>(x(rng)), static_cast<float>(y(rng)), static_cast<float>(z(rng)));
    const glm::vec3 a(offset(rng), offset(rng), offset(rng)), b(offset(rng), offset(rng), offset(rng));
    out.push_back({corner + a, corner + b, corner - a - b});
  }
  return out;
}

/// Triangles of every kind in a dims-sized grid: small and large oblique ones, axis-aligned ones on integer
/// coordinates, degenerate ones (segments, points, collinear), some partly outside.
std::vector<Triangle> random_triangles(const glm::ivec3& dims, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  auto anywhere = [&] {
    return glm::vec3(unit(rng) * (static_cast<float>(dims.x) + 4.0f) - 2.0f,
                     unit(rng) * (static_cast<float>(dims.y) + 4.0f) - 2.0f,
                     unit(rng) * (static_cast<float>(dims.z) + 4.0f) - 2.0f);
  };
  auto near = [&](const glm::vec3& p, float spread) {
    return p + glm::vec3(unit(rng) - 0.5f, unit(rng) - 0.5f, unit(rng) - 0.5f) * spread;
  };
  auto lattice = [&](const glm::vec3& p) { return glm::floor(p); };
  std::vector<Triangle> out;
  for (int n = 0; n < 1500; ++n) {  // small
    const glm::vec3 p = anywhere();
    out.push_back({p, near(p, 3.0f), near(p, 3.0f)});
  }
  for (int n = 0; n < 150; ++n) out.push_back({anywhere(), anywhere(), anywhere()});  // large
  for (int n = 0; n < 600; ++n) {  // axis-aligned, vertices on integer grid coordinates
    const glm::vec3 p = lattice(anywhere());
    const int axis = n % 3;
    glm::vec3 a = lattice(near(p, 8.0f)), b = lattice(near(p, 8.0f));
    a[axis] = p[axis];
    b[axis] = p[axis];
    out.push_back({p, a, b});
  }
  for (int n = 0; n < 600; ++n) {  // degenerate
    const glm::vec3 p = n % 2 ? lattice(anywhere()) : anywhere();
    const glm::vec3 q = n % 2 ? lattice(near(p, 6.0f)) : near(p, 6.0f);
    switch (n % 3) {
      case 0:
        out.push_back({p, p, p});
        break;
      case 1:
        out.push_back({p, q, q});
        break;
      default:
        out.push_back({p, q, p + (q - p) * 0.5f});
        break;
    }
  }
  out.push_back({{{INFINITY, 1.0f, 1.0f}, {2.0f, 1.0f, 1.0f}, {1.0f, 3.0f, 1.0f}}});  // skipped by both
  return out;
}

TEST_P(VoxelizeOnDevice, MatchesReferenceOnRandomTriangles) {
  const glm::ivec3 dims(23, 17, 29);
  const std::vector<Triangle> triangles = random_triangles(dims, 12345);
  ASSERT_GT(triangles.size(), 2500u);
  const Scene scene = make_scene(triangles);
  // Also through a fitted grid, so vertices are no longer exactly where they were written.
  Bounds grid_box;
  grid_box.add(glm::vec3(0.0f));
  grid_box.add(glm::vec3(dims));
  const GridSpec fitted = fit_grid(grid_box, 40, 1);
  {
    Device& device = device_under_test();
    expect_device_matches(device, scene, identity_grid(dims), "random triangles");
    expect_device_matches(device, scene, fitted, "random triangles, fitted grid");
    const Mask reference = voxelize_reference(scene, identity_grid(dims));
    EXPECT_GT(count_solid(reference), reference.size() / 4);
    EXPECT_LT(count_solid(reference), reference.size());
  }
}

TEST_P(VoxelizeOnDevice, MatchesReferenceWhereRoundingDecides) {
  const glm::ivec3 dims(90, 90, 90);
  const Scene scene = make_scene(near_tie_triangles(dims, 4000, 99));
  {
    Device& device = device_under_test();
    expect_device_matches(device, scene, identity_grid(dims), "near-tie triangles");
  }
}

// A triangle whose candidate box holds far more cells than one work-item may loop over on some devices
// (llvmpipe ends a work-item's loops after 65535 iterations: docs/devices.md), and a scene of such triangles
// at resolution 256, where every wall triangle spans about 64 000 candidate cells.
TEST_P(VoxelizeOnDevice, TrianglesSpanningHundredsOfThousandsOfCellsAreWhole) {
  Device& device = device_under_test();
  const glm::ivec3 dims(300, 290, 7);
  const Scene slanted = make_scene({{{{0.5f, 0.5f, 0.5f}, {299.5f, 3.0f, 6.5f}, {2.0f, 289.5f, 6.0f}}},
                                    {{{299.5f, 289.5f, 0.2f}, {299.5f, 3.0f, 6.5f}, {2.0f, 289.5f, 6.0f}}}});
  const Mask reference = voxelize_reference(slanted, identity_grid(dims));
  EXPECT_GT(count_solid(reference), 80000u);  // each triangle has 609 000 candidate cells
  expect_device_matches(device, slanted, identity_grid(dims), "two triangles across a 300x290x7 grid");
  const Scene cornell = builtin_scene("cornell");
  expect_device_matches(device, cornell, fit_grid(cornell.bounds(), 256, 1), "cornell at resolution 256");
}

TEST_P(VoxelizeOnDevice, EmptySceneAndBadGrid) {
  {
    Device& device = device_under_test();
    const Mask mask = voxelize_on_device(device, make_scene({}), identity_grid({5, 4, 3}));
    EXPECT_EQ(mask, Mask(60, 0));
    EXPECT_THROW(voxelize_on_device(device, make_scene({}), identity_grid({5, 0, 3})), UsageError);
    const Scene outside_scene = make_scene({{{{-3.0f, 1.0f, 1.0f}, {-1.5f, 2.0f, 1.0f}, {-2.0f, 1.0f, 3.0f}}}});
    const Mask outside = voxelize_on_device(device, outside_scene, identity_grid({4, 4, 4}));
    EXPECT_EQ(outside, Mask(64, 0));
  }
}

}  // namespace
}  // namespace irvol
