// Irradiance lookup (docs/method.md section 6): analytic answers for the C++ reference, and the OpenCL kernel
// against the reference on every device (tolerance 1e-5 relative: the same float operations in the same order).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "irvol/error.hpp"
#include "irvol/reference.hpp"
#include "irvol/simulation.hpp"
#include "test_scenes.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

/// A light field that is affine in the cell centre: L = (1 + 2x, 3 + y - z, 0.5 + 0.25 z) at centres.
std::vector<glm::vec3> affine_field(const GridSpec& g) {
  std::vector<glm::vec3> light(g.cell_count());
  for (int k = 0; k < g.dims.z; ++k)
    for (int j = 0; j < g.dims.y; ++j)
      for (int i = 0; i < g.dims.x; ++i) {
        const glm::vec3 c = glm::vec3(i, j, k) + glm::vec3(0.5f);
        light[g.index(i, j, k)] = glm::vec3(1.0f + 2.0f * c.x, 3.0f + c.y - c.z + 10.0f, 0.5f + 0.25f * c.z);
      }
  return light;
}

TEST(ReferenceLookup, TrilinearReproducesAnAffineFieldExactly) {
  const GridSpec grid = test::unit_grid({6, 5, 4});
  const auto field = affine_field(grid);
  const auto flags = cell_flags(grid.dims, std::vector<std::uint8_t>(grid.cell_count(), 0), 6);
  std::vector<glm::vec3> points = {{0.5f, 0.5f, 0.5f}, {1.25f, 2.0f, 3.1f}, {5.5f, 4.5f, 3.5f}, {3.0f, 3.0f, 2.0f}};
  const auto got = reference_lookup(grid.dims, flags, field, points, {}, LookupOptions{});
  for (std::size_t p = 0; p < points.size(); ++p) {
    const glm::vec3 c = points[p];
    EXPECT_NEAR(got[p].x, 1.0f + 2.0f * c.x, 1e-5f);
    EXPECT_NEAR(got[p].y, 13.0f + c.y - c.z, 1e-5f);
    EXPECT_NEAR(got[p].z, 0.5f + 0.25f * c.z, 1e-5f);
  }
  // Outside the outermost centres the lookup clamps to the edge, like a texture with CLAMP_TO_EDGE.
  const auto edge = reference_lookup(grid.dims, flags, field, {{0.1f, 0.5f, 0.5f}}, {}, LookupOptions{});
  EXPECT_NEAR(edge[0].x, 2.0f, 1e-5f);
}

TEST(ReferenceLookup, NormalAwareLookupDoesNotLightAThinWallFromBothSides) {
  // A solid wall at x = 5; only the left side (x < 5) is lit.
  const GridSpec grid = test::unit_grid({10, 4, 4});
  std::vector<std::uint8_t> solid(grid.cell_count(), 0);
  std::vector<glm::vec3> light(grid.cell_count(), glm::vec3(0.0f));
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j) {
      solid[grid.index(5, j, k)] = 1;
      for (int i = 0; i < 5; ++i) light[grid.index(i, j, k)] = glm::vec3(1.0f);
      light[grid.index(5, j, k)] = glm::vec3(1.0f);  // the final kernel lets the wall carry the arriving light
    }
  const auto flags = cell_flags(grid.dims, solid, 6);
  // The right face of the wall, facing +x, and the left face, facing -x.
  const std::vector<glm::vec3> points = {{6.0f, 2.0f, 2.0f}, {5.0f, 2.0f, 2.0f}};
  const std::vector<glm::vec3> normals = {{1, 0, 0}, {-1, 0, 0}};
  const auto plain = reference_lookup(grid.dims, flags, light, points, normals, LookupOptions{});
  LookupOptions aware;
  aware.normal_aware = true;
  const auto smart = reference_lookup(grid.dims, flags, light, points, normals, aware);
  EXPECT_GT(plain[0].x, 0.4f);  // the plain lookup bleeds light through the wall
  EXPECT_EQ(smart[0].x, 0.0f);  // the normal-aware one does not
  EXPECT_NEAR(smart[1].x, 1.0f, 1e-6f);
}

TEST(ReferenceLookup, NormalAwareLookupLeavesUnlitSamplesOut) {
  // Half the samples of the interpolation are dark and not solid: plain averaging darkens, the aware lookup
  // keeps the lit value (no dark edges).
  const GridSpec grid = test::unit_grid({4, 4, 4});
  std::vector<std::uint8_t> solid(grid.cell_count(), 0);
  std::vector<glm::vec3> light(grid.cell_count(), glm::vec3(0.0f));
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 2; ++i) light[grid.index(i, j, k)] = glm::vec3(2.0f);
  const auto flags = cell_flags(grid.dims, solid, 6);
  LookupOptions aware;
  aware.normal_aware = true;
  aware.normal_offset_cells = 0.0f;
  const auto got = reference_lookup(grid.dims, flags, light, {{2.0f, 2.0f, 2.0f}}, {{0, 0, 0}}, aware);
  EXPECT_NEAR(got[0].x, 2.0f, 1e-6f);
  const auto plain = reference_lookup(grid.dims, flags, light, {{2.0f, 2.0f, 2.0f}}, {}, LookupOptions{});
  EXPECT_NEAR(plain[0].x, 1.0f, 1e-6f);
}

IRVOL_DEVICE_TEST_SUITE(Lookup);

TEST_P(Lookup, DeviceMatchesReferenceAtRandomPoints) {
  GridSpec grid = test::unit_grid({9, 7, 8});
  // A scaled, shifted grid, so that world-to-grid conversion is exercised.
  grid.cell_size = 0.25f;
  grid.grid_to_world =
      glm::translate(glm::mat4(1.0f), glm::vec3(-1.0f, 2.0f, 0.5f)) * glm::scale(glm::mat4(1.0f), glm::vec3(0.25f));
  const auto mask = test::random_mask(grid, 0.3, 17);
  std::vector<Light> lights = {test::light_at_cell({4, 3, 4}, {5, 2, 1})};
  lights[0].position = grid.grid_to_world_point(lights[0].position);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.2f, 1.2f);
  std::uniform_real_distribution<float> n(-1.0f, 1.0f);
  std::vector<glm::vec3> points, normals;
  for (int p = 0; p < 500; ++p) {
    points.push_back(grid.grid_to_world_point(glm::vec3(u(rng) * 9.0f, u(rng) * 7.0f, u(rng) * 8.0f)));
    normals.push_back(glm::vec3(n(rng), n(rng), n(rng)));
  }
  {
    Device& device = device_under_test();
    for (Storage storage : {Storage::Float, Storage::Half}) {
      SimulationParams params;
      params.storage = storage;
      test::Lockstep both(device, grid, mask, params, lights);
      Simulation& sim = both.sim;
      ReferenceSimulation& ref = both.ref;
      both.step(20);
      for (bool normal_aware : {false, true}) {
        LookupOptions options;
        options.normal_aware = normal_aware;
        const auto got = sim.lookup(points, normals, options);
        const auto want = ref.lookup(points, normals, options);
        ASSERT_EQ(got.size(), want.size());
        float largest = 0.0f;
        for (const auto& w : want) largest = std::max({largest, w.x, w.y, w.z});
        ASSERT_GT(largest, 0.0f);
        for (std::size_t p = 0; p < got.size(); ++p)
          for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(got[p][ch], want[p][ch], 1e-5f * largest) << p;
      }
    }
  }
}

TEST_P(Lookup, SetLightRoundTripsThroughTheDevice) {
  const GridSpec grid = test::unit_grid({5, 4, 3});
  {
    Device& device = device_under_test();
    // Every third cell solid: solid cells are stored with their light negated, which must not show.
    std::vector<std::uint8_t> mask(grid.cell_count(), 0);
    for (std::size_t c = 0; c < mask.size(); c += 3) mask[c] = 1;
    for (const Storage storage : {Storage::Float, Storage::Half}) {
      SimulationParams params;
      params.storage = storage;
      Simulation sim(device, grid, mask, params);
      std::vector<float> rgb(grid.cell_count() * 3);
      for (std::size_t i = 0; i < rgb.size(); ++i) rgb[i] = 0.125f * static_cast<float>(i);  // exact in half
      sim.set_light(rgb);
      EXPECT_EQ(sim.download_light(), rgb) << to_string(storage);
      rgb[7] = -1.0f;
      EXPECT_THROW(sim.set_light(rgb), UsageError);
      rgb[7] = std::nanf("");
      EXPECT_THROW(sim.set_light(rgb), UsageError);
    }
  }
}

}  // namespace
}  // namespace irvol
