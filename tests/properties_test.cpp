// Properties docs/method.md states (sections 3 and 9), checked on every OpenCL device and on the C++ reference.
#include <gtest/gtest.h>

#include <algorithm>

#include "irvol/reference.hpp"
#include "irvol/simulation.hpp"
#include "test_scenes.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

SimulationParams make_params(KernelKind kernel, int neighbours, float preservation) {
  SimulationParams p;
  p.kernel = kernel;
  p.neighbours = neighbours;
  p.preservation = preservation;
  return p;
}

/// Runs `updates` updates on `device` and returns the light (three floats per cell).
std::vector<float> run(Device& device, const GridSpec& grid, const std::vector<std::uint8_t>& mask,
                       const std::vector<Light>& lights, const SimulationParams& params, int updates) {
  Simulation sim(device, grid, mask, params);
  sim.set_lights(lights);
  sim.reset();
  sim.step(updates);
  return sim.download_light();
}

/// A closed box room: solid shell one cell thick around an empty interior.
std::vector<std::uint8_t> closed_room(const GridSpec& grid) {
  std::vector<std::uint8_t> mask(grid.cell_count(), 0);
  for (int k = 0; k < grid.dims.z; ++k)
    for (int j = 0; j < grid.dims.y; ++j)
      for (int i = 0; i < grid.dims.x; ++i)
        if (i == 0 || j == 0 || k == 0 || i == grid.dims.x - 1 || j == grid.dims.y - 1 || k == grid.dims.z - 1)
          mask[grid.index(i, j, k)] = 1;
  return mask;
}

IRVOL_DEVICE_TEST_SUITE(Properties);

TEST_P(Properties, StandardBlurNeverExceedsTheBrightestSource) {
  const GridSpec grid = test::unit_grid({12, 12, 12});
  const auto mask = test::random_mask(grid, 0.2, 21);
  const std::vector<Light> lights = {test::light_at_cell({3, 3, 3}, {5, 1, 2}),
                                          test::light_at_cell({8, 8, 8}, {1, 7, 2})};
  {
    Device& device = device_under_test();
    for (int neighbours : {6, 18, 26}) {
      const auto light = run(device, grid, mask, lights, make_params(KernelKind::Blur, neighbours, 1.0f), 200);
      for (std::size_t c = 0; c < light.size() / 3; ++c) {
        EXPECT_LE(light[c * 3 + 0], 5.0f);
        EXPECT_LE(light[c * 3 + 1], 7.0f);
        EXPECT_LE(light[c * 3 + 2], 2.0f);
      }
      // Away from the sources the blur keeps well below them (it darkens near geometry: thesis fig. 3.7).
      EXPECT_LT(light[grid.index(6, 6, 6) * 3 + 1], 7.0f * 0.5f);
    }
  }
}

TEST_P(Properties, ContributionWithoutPreservationTendsToTheSourceInAClosedRoom) {
  const GridSpec grid = test::unit_grid({9, 8, 7});
  const auto mask = closed_room(grid);
  const glm::vec3 source(2.0f, 1.0f, 0.5f);
  const std::vector<Light> lights = {test::light_at_cell({2, 3, 3}, source)};
  {
    Device& device = device_under_test();
    for (KernelKind kernel : {KernelKind::Contribution, KernelKind::Final}) {
      Simulation sim(device, grid, mask, make_params(kernel, 6, 1.0f));
      sim.set_lights(lights);
      sim.reset();
      const ConvergenceReport report = sim.run_until_converged(1e-6f, 20000);
      EXPECT_TRUE(report.converged) << "last change " << report.last_change;
      const auto light = sim.download_light();
      for (int k = 1; k < grid.dims.z - 1; ++k)
        for (int j = 1; j < grid.dims.y - 1; ++j)
          for (int i = 1; i < grid.dims.x - 1; ++i)
            for (int ch = 0; ch < 3; ++ch)
              EXPECT_NEAR(light[grid.index(i, j, k) * 3 + ch], source[ch], 1e-3f * source[ch]);
    }
  }
}

TEST_P(Properties, PreservationLowersEveryValue) {
  const GridSpec grid = test::unit_grid({10, 10, 10});
  const auto mask = test::random_mask(grid, 0.15, 4);
  const std::vector<Light> lights = {test::light_at_cell({4, 4, 4}, {3, 3, 3})};
  {
    Device& device = device_under_test();
    for (KernelKind kernel : {KernelKind::Contribution, KernelKind::Final}) {
      const auto full = run(device, grid, mask, lights, make_params(kernel, 6, 1.0f), 80);
      const auto preserved = run(device, grid, mask, lights, make_params(kernel, 6, 0.9f), 80);
      const std::size_t light_cell = grid.index(4, 4, 4);
      int lowered = 0;
      for (std::size_t c = 0; c < grid.cell_count(); ++c) {
        for (int ch = 0; ch < 3; ++ch) {
          const float a = full[c * 3 + ch];
          const float b = preserved[c * 3 + ch];
          EXPECT_LE(b, a);
          if (c != light_cell && a > 0.0f) {
            EXPECT_LT(b, a) << "cell " << c;
            ++lowered;
          }
        }
      }
      EXPECT_GT(lowered, 300);
    }
  }
}

TEST_P(Properties, DiagonalSamplingLightsCellsThatFaceNeighboursCannotReach) {
  // Two open pockets in solid rock meet only along an edge ((2,2,1)-(3,3,1)): a concave corner the
  // 6-neighbourhood cannot cross; 18 and 26 neighbours can (thesis fig. 3.18).
  const GridSpec grid = test::unit_grid({7, 7, 3});
  std::vector<std::uint8_t> mask(grid.cell_count(), 1);
  for (int j = 1; j <= 2; ++j)
    for (int i = 1; i <= 2; ++i) mask[grid.index(i, j, 1)] = 0;
  for (int j = 3; j <= 5; ++j)
    for (int i = 3; i <= 5; ++i) mask[grid.index(i, j, 1)] = 0;
  const std::vector<Light> lights = {test::light_at_cell({1, 1, 1}, {1, 1, 1})};
  {
    Device& device = device_under_test();
    for (KernelKind kernel : {KernelKind::Contribution, KernelKind::Final}) {
      const auto six = run(device, grid, mask, lights, make_params(kernel, 6, 0.95f), 50);
      EXPECT_EQ(six[grid.index(4, 4, 1) * 3], 0.0f);
      for (int neighbours : {18, 26}) {
        const auto diagonal = run(device, grid, mask, lights, make_params(kernel, neighbours, 0.95f), 50);
        EXPECT_GT(diagonal[grid.index(4, 4, 1) * 3], 0.01f) << neighbours;
        EXPECT_GT(diagonal[grid.index(5, 5, 1) * 3], 0.0f) << neighbours;
      }
    }
  }
}

TEST_P(Properties, SealedRoomReceivesNoLightFromOutside) {
  const GridSpec grid = test::unit_grid({12, 9, 9});
  std::vector<std::uint8_t> mask(grid.cell_count(), 0);
  // A sealed 5x5x5 room (walls included) at x = 6..10; the light is outside it at x = 2.
  for (int k = 2; k <= 6; ++k)
    for (int j = 2; j <= 6; ++j)
      for (int i = 6; i <= 10; ++i)
        if (i == 6 || i == 10 || j == 2 || j == 6 || k == 2 || k == 6) mask[grid.index(i, j, k)] = 1;
  const std::vector<Light> lights = {test::light_at_cell({2, 4, 4}, {10, 10, 10})};
  {
    Device& device = device_under_test();
    for (KernelKind kernel : {KernelKind::Blur, KernelKind::Contribution, KernelKind::Final}) {
      for (int neighbours : {6, 18, 26}) {
        const auto light = run(device, grid, mask, lights, make_params(kernel, neighbours, 1.0f), 150);
        for (int k = 3; k <= 5; ++k)
          for (int j = 3; j <= 5; ++j)
            for (int i = 7; i <= 9; ++i)
              for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(light[grid.index(i, j, k) * 3 + ch], 0.0f);
        // The outside face of the wall is lit, so the test would see a leak.
        EXPECT_GT(light[grid.index(5, 4, 4) * 3], 0.0f);
      }
    }
  }
}

TEST_P(Properties, SymmetricSceneGivesSymmetricLight) {
  // Mirror-symmetric in x about the centre cell, with the light on the mirror plane.
  const GridSpec grid = test::unit_grid({11, 9, 7});
  auto mask = test::random_mask(grid, 0.2, 8);
  for (int k = 0; k < grid.dims.z; ++k)
    for (int j = 0; j < grid.dims.y; ++j)
      for (int i = 0; i < grid.dims.x; ++i) mask[grid.index(grid.dims.x - 1 - i, j, k)] = mask[grid.index(i, j, k)];
  mask[grid.index(5, 4, 3)] = 0;
  const std::vector<Light> lights = {test::light_at_cell({5, 4, 3}, {4, 2, 1})};
  {
    Device& device = device_under_test();
    for (KernelKind kernel : {KernelKind::Blur, KernelKind::Contribution, KernelKind::Final}) {
      for (int neighbours : {6, 26}) {
        const auto light = run(device, grid, mask, lights, make_params(kernel, neighbours, 0.98f), 60);
        float largest = 0.0f;
        for (float v : light) largest = std::max(largest, v);
        for (int k = 0; k < grid.dims.z; ++k)
          for (int j = 0; j < grid.dims.y; ++j)
            for (int i = 0; i < grid.dims.x; ++i)
              for (int ch = 0; ch < 3; ++ch)
                EXPECT_NEAR(light[grid.index(i, j, k) * 3 + ch], light[grid.index(grid.dims.x - 1 - i, j, k) * 3 + ch],
                            1e-5f * largest);
      }
    }
  }
}

TEST_P(Properties, CostIsFreeOfLightCountByConstruction) {
  // The diffusion kernel's signature holds no light list: lights only enter through the per-cell injection,
  // so a thousand lights in one cell cost and give the same as one light of their summed colour.
  const GridSpec grid = test::unit_grid({8, 8, 8});
  const auto mask = test::random_mask(grid, 0.1, 5);
  std::vector<Light> many(1000, test::light_at_cell({4, 4, 4}, {0.5f, 0.25f, 0.125f}));
  const std::vector<Light> one = {test::light_at_cell({4, 4, 4}, {500.0f, 250.0f, 125.0f})};
  EXPECT_EQ(injection_from(grid, place_lights(grid, mask, many)).cells.size(), 1u);
  {
    Device& device = device_under_test();
    const auto params = make_params(KernelKind::Final, 26, 0.95f);
    EXPECT_EQ(run(device, grid, mask, many, params, 40), run(device, grid, mask, one, params, 40));
  }
  ReferenceSimulation ref(grid, mask, make_params(KernelKind::Final, 26, 0.95f));
  ref.set_lights(many);
  EXPECT_EQ(ref.light_placements().size(), 1000u);
}

TEST_P(Properties, ConvergenceReportsTheUpdatesItTook) {
  const GridSpec grid = test::unit_grid({8, 8, 8});
  const auto mask = closed_room(grid);
  const std::vector<Light> lights = {test::light_at_cell({3, 3, 3}, {1, 1, 1})};
  {
    Device& device = device_under_test();
    Simulation sim(device, grid, mask, make_params(KernelKind::Contribution, 6, 0.9f));
    sim.set_lights(lights);
    sim.reset();
    const ConvergenceReport report = sim.run_until_converged(1e-5f, 5000);
    ASSERT_TRUE(report.converged);
    EXPECT_LT(report.last_change, 1e-5f);
    EXPECT_GT(report.updates, 5);
    EXPECT_EQ(sim.updates_run(), report.updates);
    // The reference takes the same number of updates to get there.
    ReferenceSimulation ref(grid, mask, make_params(KernelKind::Contribution, 6, 0.9f));
    ref.set_lights(lights);
    ref.reset();
    int updates = 0;
    float change = 1.0f;
    while (change >= 1e-5f && updates < 5000) {
      change = ref.step_measuring_change();
      ++updates;
    }
    EXPECT_NEAR(updates, report.updates, 1);
  }
}

}  // namespace
}  // namespace irvol
