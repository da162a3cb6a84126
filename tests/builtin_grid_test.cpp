// Built-in scenes and grid fitting (docs/method.md section 1).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <string>
#include <tuple>

#include <glm/geometric.hpp>

#include "irvol/error.hpp"
#include "irvol/grid.hpp"
#include "irvol/scene.hpp"

namespace irvol {
namespace {

void expect_vec3_eq(const glm::vec3& actual, const glm::vec3& expected) {
  EXPECT_FLOAT_EQ(actual.x, expected.x);
  EXPECT_FLOAT_EQ(actual.y, expected.y);
  EXPECT_FLOAT_EQ(actual.z, expected.z);
}

Bounds make_bounds(const glm::vec3& lo, const glm::vec3& hi) {
  Bounds b;
  b.add(lo);
  b.add(hi);
  return b;
}

/// Everything a fitted grid must satisfy: the bounds strictly clear of the padding cells (not even on their
/// faces, which the voxelizer's closed cells would count), cubic cells, bounds centred, and world_to_grid
/// inverse to grid_to_world_point.
void expect_fits(const GridSpec& grid, const Bounds& bounds, int padding) {
  const glm::vec3 lo = grid.world_to_grid(bounds.lo);
  const glm::vec3 hi = grid.world_to_grid(bounds.hi);
  for (int a = 0; a < 3; ++a) {
    SCOPED_TRACE("axis " + std::to_string(a));
    EXPECT_GT(lo[a], static_cast<float>(padding));
    EXPECT_LT(hi[a], static_cast<float>(grid.dims[a] - padding));
    // Centred: as much room below the bounds as above them.
    EXPECT_NEAR(lo[a], static_cast<float>(grid.dims[a]) - hi[a], 1e-3f);
    // Cubic: one cell is cell_size world units on every axis.
    EXPECT_FLOAT_EQ(grid.grid_to_world[a][a], grid.cell_size);
  }
  const glm::vec3 samples[] = {bounds.lo, bounds.hi, (bounds.lo + bounds.hi) * 0.5f,
                               bounds.lo * 0.3f + bounds.hi * 0.7f};
  for (const glm::vec3& p : samples) {
    const glm::vec3 back = grid.grid_to_world_point(grid.world_to_grid(p));
    const float scale = std::max({1.0f, std::fabs(bounds.lo.x), std::fabs(bounds.lo.y), std::fabs(bounds.lo.z),
                                  std::fabs(bounds.hi.x), std::fabs(bounds.hi.y), std::fabs(bounds.hi.z)});
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(back[a], p[a], 1e-4f * scale);
  }
}

TEST(BuiltinScenes, NamesAreCornellAndCorridor) {
  EXPECT_EQ(builtin_scene_names(), (std::vector<std::string>{"cornell", "corridor"}));
  for (const std::string& name : builtin_scene_names()) {
    const Scene scene = builtin_scene(name);
    EXPECT_EQ(scene.name, "builtin:" + name);
    EXPECT_EQ(scene.triangle_material.size(), scene.triangle_count());
    for (std::uint32_t m : scene.triangle_material) EXPECT_LT(m, scene.materials.size());
    for (std::uint32_t i : scene.indices) EXPECT_LT(i, scene.positions.size());
    EXPECT_TRUE(scene.warnings.empty());
  }
}

TEST(BuiltinScenes, UnknownNameThrowsUsageErrorListingValidNames) {
  try {
    builtin_scene("sponza");
    FAIL() << "no exception";
  } catch (const UsageError& e) {
    const std::string text = e.what();
    EXPECT_NE(text.find("sponza"), std::string::npos) << text;
    EXPECT_NE(text.find("cornell"), std::string::npos) << text;
    EXPECT_NE(text.find("corridor"), std::string::npos) << text;
  }
  EXPECT_THROW(builtin_scene(""), UsageError);
  EXPECT_THROW(load_scene("builtin:Cornell"), UsageError);
}

TEST(BuiltinScenes, CornellBoxMatchesThePublishedData) {
  const Scene scene = builtin_scene("cornell");
  // 8 room quads (the ceiling as four around the light), 5 per block (top and four sides) and the light quad,
  // two triangles each.
  EXPECT_EQ(scene.triangle_count(), 38u);
  const Bounds b = scene.bounds();
  expect_vec3_eq(b.lo, {0.0f, 0.0f, 0.0f});
  expect_vec3_eq(b.hi, {556.0f, 548.8f, 559.2f});

  ASSERT_EQ(scene.materials.size(), 4u);
  std::set<std::string> names;
  for (const Material& m : scene.materials) names.insert(m.name);
  EXPECT_EQ(names, (std::set<std::string>{"white", "red", "green", "light"}));
  for (const Material& m : scene.materials) {
    if (m.name == "white") expect_vec3_eq(m.base_color, {0.885809f, 0.698859f, 0.666422f});
    if (m.name == "red") expect_vec3_eq(m.base_color, {0.570068f, 0.0430135f, 0.0443706f});
    if (m.name == "green") expect_vec3_eq(m.base_color, {0.105421f, 0.37798f, 0.076425f});
  }

  // The light is the published quad, emitting the emission RGB downwards; no punctual light.
  EXPECT_TRUE(scene.lights.empty());
  double light_area = 0.0, ceiling_area = 0.0;
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const Material& m = scene.materials[scene.triangle_material[t]];
    const glm::vec3 a = scene.positions[scene.indices[3 * t]], b1 = scene.positions[scene.indices[3 * t + 1]],
                    c = scene.positions[scene.indices[3 * t + 2]];
    const glm::vec3 n = glm::cross(b1 - a, c - a);
    const bool ceiling = a.y == 548.8f && b1.y == 548.8f && c.y == 548.8f;
    if (m.name == "light") {
      expect_vec3_eq(m.emission, {18.387f, 10.9873f, 2.75357f});
      expect_vec3_eq(m.base_color, glm::vec3(0.78f));
      EXPECT_TRUE(ceiling);
      EXPECT_LT(n.y, 0.0f) << "the light faces down";
      for (const glm::vec3& p : {a, b1, c}) {
        EXPECT_TRUE(p.x >= 213.0f && p.x <= 343.0f && p.z >= 227.0f && p.z <= 332.0f);
      }
      light_area += 0.5 * glm::length(n);
    } else {
      expect_vec3_eq(m.emission, glm::vec3(0.0f));
      if (ceiling) {
        EXPECT_LT(n.y, 0.0f) << "the ceiling faces down";
        ceiling_area += 0.5 * glm::length(n);
      }
    }
  }
  EXPECT_NEAR(light_area, 130.0 * 105.0, 1e-2);
  EXPECT_NEAR(ceiling_area + light_area, 556.0 * 559.2, 1.0);

  // Wall colours: every vertex of a red triangle lies on the red wall (x >= 549.6), of a green one on x = 0;
  // each coloured wall is one quad.
  std::size_t red = 0, green = 0;
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const std::string& material = scene.materials[scene.triangle_material[t]].name;
    for (int c = 0; c < 3; ++c) {
      const glm::vec3 p = scene.positions[scene.indices[3 * t + static_cast<std::size_t>(c)]];
      if (material == "red") {
        EXPECT_GE(p.x, 549.6f);
      }
      if (material == "green") {
        EXPECT_EQ(p.x, 0.0f);
      }
    }
    red += material == "red";
    green += material == "green";
  }
  EXPECT_EQ(red, 2u);
  EXPECT_EQ(green, 2u);

  // Open towards -z: no triangle lies in the plane z = 0 (the floor and walls only touch it with an edge).
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    int on_front = 0;
    for (int c = 0; c < 3; ++c) {
      on_front += scene.positions[scene.indices[3 * t + static_cast<std::size_t>(c)]].z == 0.0f;
    }
    EXPECT_LT(on_front, 3) << "triangle " << t;
  }
}

TEST(BuiltinScenes, CorridorHasThreeDistinctColouredLightsInside) {
  const Scene scene = builtin_scene("corridor");
  // Eight closed boxes (floor, ceiling, four outer walls, two inner walls) of 12 triangles.
  EXPECT_EQ(scene.triangle_count(), 96u);
  const Bounds b = scene.bounds();
  expect_vec3_eq(b.lo, {0.0f, 0.0f, 0.0f});
  expect_vec3_eq(b.hi, {10.0f, 3.0f, 10.0f});
  ASSERT_EQ(scene.lights.size(), 3u);
  std::set<std::tuple<float, float, float>> colours;
  for (const Light& light : scene.lights) {
    for (int a = 0; a < 3; ++a) {
      EXPECT_GT(light.position[a], b.lo[a]) << light.name;
      EXPECT_LT(light.position[a], b.hi[a]) << light.name;
    }
    colours.insert({light.color.x, light.color.y, light.color.z});
    // HDR: one channel well above 1 (red, green or blue light).
    EXPECT_GT(std::max({light.color.x, light.color.y, light.color.z}), 1.0f) << light.name;
  }
  EXPECT_EQ(colours.size(), 3u);
  EXPECT_GE(scene.materials.size(), 1u);
}

TEST(FitGrid, CornellAtResolution64) {
  const Bounds bounds = builtin_scene("cornell").bounds();
  const GridSpec grid = fit_grid(bounds, 64, 1);
  // z (559.2) is longest: 62 inner cells of 559.2/62; x: ceil(556/9.019) = 62, y: ceil(548.8/9.019) = 61.
  EXPECT_EQ(grid.dims, glm::ivec3(64, 63, 64));
  // The bare fit 559.2 / 62, made 4e-6 larger so the bounds stay off the padding.
  EXPECT_NEAR(grid.cell_size, 559.2f / 62.0f * (1.0f + 4e-6f), 1e-6f);
  EXPECT_GT(grid.cell_size, 559.2f / 62.0f);
  EXPECT_EQ(grid.cell_count(), 64u * 63u * 64u);
  expect_fits(grid, bounds, 1);
  // The longest axis is filled up to that margin: its bounds lie just inside the padding faces.
  EXPECT_NEAR(grid.world_to_grid(bounds.lo).z, 1.0f, 2e-4f);
  EXPECT_NEAR(grid.world_to_grid(bounds.hi).z, 63.0f, 2e-4f);
  // The grid's centre is the bounds' centre.
  const glm::vec3 centre = grid.grid_to_world_point(glm::vec3(grid.dims) * 0.5f);
  EXPECT_NEAR(centre.x, 278.0f, 1e-3f);
  EXPECT_NEAR(centre.y, 274.4f, 1e-3f);
  EXPECT_NEAR(centre.z, 279.6f, 1e-3f);
  // gridToWorld is translate(origin) * scale(cell_size).
  for (int column = 0; column < 3; ++column) {
    for (int row = 0; row < 4; ++row) {
      if (row != column) {
        EXPECT_EQ(grid.grid_to_world[column][row], 0.0f) << column << "," << row;
      }
    }
  }
  EXPECT_EQ(grid.grid_to_world[3][3], 1.0f);
  expect_vec3_eq(grid.grid_to_world_point(glm::vec3(0.0f)), glm::vec3(grid.grid_to_world[3]));
}

TEST(FitGrid, EveryAxisCanBeTheLongest) {
  const glm::vec3 extents[] = {{7.0f, 2.0f, 3.0f}, {2.0f, 7.0f, 3.0f}, {2.0f, 3.0f, 7.0f}};
  for (const glm::vec3& extent : extents) {
    const Bounds bounds = make_bounds({-1.0f, 5.0f, 100.0f}, glm::vec3(-1.0f, 5.0f, 100.0f) + extent);
    for (int padding : {0, 1, 3}) {
      const GridSpec grid = fit_grid(bounds, 40, padding);
      SCOPED_TRACE("padding " + std::to_string(padding));
      const int longest = extent.x == 7.0f ? 0 : extent.y == 7.0f ? 1 : 2;
      EXPECT_EQ(grid.dims[longest], 40);
      for (int a = 0; a < 3; ++a) {
        const int inner = static_cast<int>(std::ceil(extent[a] / (7.0f / static_cast<float>(40 - 2 * padding))));
        if (a != longest) {
          EXPECT_EQ(grid.dims[a], inner + 2 * padding) << "axis " << a;
        }
      }
      expect_fits(grid, bounds, padding);
    }
  }
}

TEST(FitGrid, WholeNumberOfCellsDoesNotGainACellFromRounding) {
  // 0.1 m per cell: x is exactly 30 cells wide, y 10, z 7; float noise must not make any of them 31/11/8.
  const Bounds bounds = make_bounds({0.1f, 0.2f, 0.3f}, {3.1f, 1.2f, 1.0f});
  const GridSpec grid = fit_grid(bounds, 32, 1);
  EXPECT_EQ(grid.dims, glm::ivec3(32, 12, 9));
  expect_fits(grid, bounds, 1);
  // Exactly 10 cells of 1 m in y and z, 20 in x: no extra cell, and still clear of the padding.
  const Bounds whole = make_bounds({0.0f, 0.0f, 0.0f}, {20.0f, 10.0f, 10.0f});
  const GridSpec whole_grid = fit_grid(whole, 22, 1);
  EXPECT_EQ(whole_grid.dims, glm::ivec3(22, 12, 12));
  expect_fits(whole_grid, whole, 1);
  // Just over a whole number (by 1e-4 relative, far more than float noise) gains the cell it needs.
  const Bounds over = make_bounds({0.0f, 0.0f, 0.0f}, {20.0f, 10.001f, 10.0f});
  EXPECT_EQ(fit_grid(over, 22, 1).dims, glm::ivec3(22, 13, 12));
  expect_fits(fit_grid(over, 22, 1), over, 1);
}

TEST(FitGrid, FlatAndThinBoundsGetOneInnerCell) {
  // A plane (zero extent in y) and a line (zero in y and z).
  const GridSpec plane = fit_grid(make_bounds({0.0f, 2.0f, 0.0f}, {4.0f, 2.0f, 2.0f}), 10, 1);
  EXPECT_EQ(plane.dims, glm::ivec3(10, 3, 6));
  EXPECT_NEAR(plane.world_to_grid({0.0f, 2.0f, 0.0f}).y, 1.5f, 1e-5f);
  const GridSpec line = fit_grid(make_bounds({0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 5.0f}), 7, 2);
  EXPECT_EQ(line.dims, glm::ivec3(5, 5, 7));
  EXPECT_NEAR(line.cell_size, 5.0f / 3.0f, 1e-5f);
}

TEST(FitGrid, RejectsBadInput) {
  const Bounds unit = make_bounds({0.0f, 0.0f, 0.0f}, {1.0f, 1.0f, 1.0f});
  EXPECT_THROW(fit_grid(unit, 2, 1), UsageError);
  EXPECT_THROW(fit_grid(unit, 0, 0), UsageError);
  EXPECT_THROW(fit_grid(unit, -5, 1), UsageError);
  EXPECT_THROW(fit_grid(unit, 4, 2), UsageError);
  EXPECT_THROW(fit_grid(unit, 10, -1), UsageError);
  EXPECT_NO_THROW(fit_grid(unit, 3, 1));
  EXPECT_NO_THROW(fit_grid(unit, 1, 0));
  EXPECT_THROW(fit_grid(Bounds{}, 64, 1), UsageError);
  EXPECT_THROW(fit_grid(make_bounds({1.0f, 1.0f, 1.0f}, {1.0f, 1.0f, 1.0f}), 64, 1), UsageError);
  EXPECT_THROW(fit_grid(make_bounds({0.0f, 0.0f, 0.0f}, {INFINITY, 1.0f, 1.0f}), 64, 1), UsageError);
  Bounds nan_bounds = unit;
  nan_bounds.hi.y = NAN;
  EXPECT_THROW(fit_grid(nan_bounds, 64, 1), UsageError);
  // A cell too large for single precision.
  EXPECT_THROW(fit_grid(make_bounds({-3e38f, 0.0f, 0.0f}, {3e38f, 1.0f, 1.0f}), 3, 1), UsageError);
}

TEST(FitGridDims, CubicCellsFitTheTightestAxis) {
  const Bounds bounds = builtin_scene("cornell").bounds();
  // 31 x 17 x 50 cells: y is tightest (548.8 / 15 = 36.59 mm per cell).
  const GridSpec grid = fit_grid_dims(bounds, {31, 17, 50}, 1);
  EXPECT_EQ(grid.dims, glm::ivec3(31, 17, 50));
  EXPECT_NEAR(grid.cell_size, 548.8f / 15.0f, 1e-3f);
  expect_fits(grid, bounds, 1);
  EXPECT_NEAR(grid.world_to_grid(bounds.lo).y, 1.0f, 1e-4f);
  EXPECT_NEAR(grid.world_to_grid(bounds.hi).y, 16.0f, 1e-4f);
  // Other axes have room to spare, centred.
  EXPECT_GT(grid.world_to_grid(bounds.lo).x, 1.5f);

  // An axis of zero extent imposes nothing.
  const GridSpec plane = fit_grid_dims(make_bounds({0.0f, 0.0f, 0.0f}, {2.0f, 0.0f, 1.0f}), {6, 3, 6}, 1);
  EXPECT_NEAR(plane.cell_size, 0.5f, 1e-5f);
  EXPECT_NEAR(plane.world_to_grid({0.0f, 0.0f, 0.0f}).y, 1.5f, 1e-5f);
}

TEST(FitGridDims, RejectsBadInput) {
  const Bounds unit = make_bounds({0.0f, 0.0f, 0.0f}, {1.0f, 1.0f, 1.0f});
  EXPECT_THROW(fit_grid_dims(unit, {2, 8, 8}, 1), UsageError);
  EXPECT_THROW(fit_grid_dims(unit, {8, 8, 4}, 2), UsageError);
  EXPECT_THROW(fit_grid_dims(unit, {8, -8, 8}, 0), UsageError);
  EXPECT_THROW(fit_grid_dims(unit, {8, 8, 8}, -1), UsageError);
  EXPECT_NO_THROW(fit_grid_dims(unit, {3, 3, 3}, 1));
  EXPECT_THROW(fit_grid_dims(Bounds{}, {8, 8, 8}, 1), UsageError);
  EXPECT_THROW(fit_grid_dims(make_bounds({2.0f, 2.0f, 2.0f}, {2.0f, 2.0f, 2.0f}), {8, 8, 8}, 1), UsageError);
  EXPECT_THROW(fit_grid_dims(make_bounds({0.0f, 0.0f, -INFINITY}, {1.0f, 1.0f, 1.0f}), {8, 8, 8}, 1), UsageError);
}

TEST(GridSpec, WorldAndGridPointsRoundTrip) {
  const GridSpec grid = fit_grid(make_bounds({-12.5f, 3.0f, 1000.0f}, {7.25f, 9.0f, 1004.0f}), 50, 1);
  for (float t : {0.0f, 0.123f, 0.5f, 0.999f, 1.0f}) {
    const glm::vec3 p = glm::vec3(-12.5f, 3.0f, 1000.0f) * (1.0f - t) + glm::vec3(7.25f, 9.0f, 1004.0f) * t;
    const glm::vec3 back = grid.grid_to_world_point(grid.world_to_grid(p));
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(back[a], p[a], 1e-4f * std::max(1.0f, std::fabs(p[a])));
  }
  // Cell (i, j, k) spans [i, i+1): the centre of cell (3, 4, 5) maps back into that cell.
  const glm::vec3 g = grid.world_to_grid(grid.grid_to_world_point({3.5f, 4.5f, 5.5f}));
  EXPECT_EQ(glm::ivec3(glm::floor(g)), glm::ivec3(3, 4, 5));

  // A hand-built rotated grid (90 degrees about y, scale 2, translation) uses the general inverse.
  GridSpec rotated;
  rotated.dims = {4, 4, 4};
  rotated.cell_size = 2.0f;
  rotated.grid_to_world =
      glm::mat4(glm::vec4(0, 0, -2, 0), glm::vec4(0, 2, 0, 0), glm::vec4(2, 0, 0, 0), glm::vec4(10, 20, 30, 1));
  const glm::vec3 w = rotated.grid_to_world_point({1.0f, 2.0f, 3.0f});
  expect_vec3_eq(w, {16.0f, 24.0f, 28.0f});
  const glm::vec3 back = rotated.world_to_grid(w);
  EXPECT_NEAR(back.x, 1.0f, 1e-5f);
  EXPECT_NEAR(back.y, 2.0f, 1e-5f);
  EXPECT_NEAR(back.z, 3.0f, 1e-5f);
}

}  // namespace
}  // namespace irvol
