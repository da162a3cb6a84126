// The cell visibility extension (docs/method.md section 5) on every OpenCL device: kernels against the C++
// reference (light, V and nearest light), analytic cases, moving lights and the documented limitation.
//
// Tolerances as in kernels_test: V and light 1e-5 (float) / 2e-3 (half) relative to the largest value; the
// nearest-light indices are integers computed from integer distances and must be identical.
#include <gtest/gtest.h>

#include "irvol/error.hpp"
#include "irvol/reference.hpp"
#include "irvol/simulation.hpp"
#include "test_scenes.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

double tolerance_for(Storage storage) { return storage == Storage::Half ? 2e-3 : 1e-5; }

double max_difference(const std::vector<float>& a, const std::vector<float>& b) {
  double worst = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, std::fabs(static_cast<double>(a[i]) - b[i]));
  return worst;
}

SimulationParams visibility_params(KernelKind kernel, int neighbours, float preservation, Storage storage,
                                   float threshold) {
  SimulationParams p;
  p.kernel = kernel;
  p.neighbours = neighbours;
  p.preservation = preservation;
  p.storage = storage;
  p.visibility = true;
  p.visibility_threshold = threshold;
  return p;
}

/// Runs device and reference side by side and compares light, V and nearest.
void expect_same(Simulation& sim, const ReferenceSimulation& ref, Storage storage, const std::string& what) {
  SCOPED_TRACE(what);
  EXPECT_LE(test::max_relative_difference(sim.download_light(), ref.light_flat()), tolerance_for(storage));
  EXPECT_LE(max_difference(sim.download_visibility(), ref.visibility()), tolerance_for(storage));
  EXPECT_EQ(sim.download_nearest(), ref.nearest());
}

IRVOL_DEVICE_TEST_SUITE(Visibility);

TEST_P(Visibility, EveryVariantMatchesReferenceOnRandomMasks) {
  const GridSpec grid = test::unit_grid({14, 9, 11});
  const auto mask = test::random_mask(grid, 0.25, 31);
  auto lights = test::random_lights(grid, 13);
  // Two lights at the same distance from many cells, so that ties in distance are exercised.
  lights.push_back(test::light_at_cell({4, 4, 5}, {1, 0, 0}));
  lights.push_back(test::light_at_cell({8, 4, 5}, {0, 1, 0}));
  {
    Device& device = device_under_test();
    for (KernelKind kernel : {KernelKind::Blur, KernelKind::Contribution, KernelKind::Final}) {
      for (int neighbours : {6, 26}) {
        for (Storage storage : {Storage::Float, Storage::Half}) {
          for (float threshold : {0.5f, 1.0f}) {
            SimulationParams params =
                visibility_params(kernel, neighbours, kernel == KernelKind::Blur ? 1.0f : 0.97f, storage, threshold);
            test::Lockstep both(device, grid, mask, params, lights);
            Simulation& sim = both.sim;
            ReferenceSimulation& ref = both.ref;
            both.step(50);
            expect_same(sim, ref, storage,
                        device.info().name + " " + to_string(kernel) + "/" + std::to_string(neighbours) + "/" +
                            to_string(storage) + "/T=" + std::to_string(threshold));
          }
        }
      }
    }
  }
}

TEST_P(Visibility, MovingLightsMatchReference) {
  const GridSpec grid = test::unit_grid({16, 10, 12});
  const auto mask = test::random_mask(grid, 0.2, 4);
  {
    Device& device = device_under_test();
    for (Storage storage : {Storage::Float, Storage::Half}) {
      const SimulationParams params = visibility_params(KernelKind::Final, 6, 0.98f, storage, 0.5f);
      std::vector<Light> lights = test::random_lights(grid, 8);
      test::Lockstep both(device, grid, mask, params, lights);
      Simulation& sim = both.sim;
      ReferenceSimulation& ref = both.ref;
      for (int move = 0; move < 6; ++move) {
        for (Light& l : lights) l.position += glm::vec3(1.1f, 0.6f, -0.8f);
        if (move == 3) lights.pop_back();  // a shorter light list leaves stale indices behind
        both.set_lights(lights);
        both.step(9);
      }
      expect_same(sim, ref, storage, device.info().name + " " + to_string(storage));
    }
  }
}

TEST_P(Visibility, SeveralLightsInOneCellPickTheLowestIndex) {
  const GridSpec grid = test::unit_grid({8, 8, 8});
  std::vector<std::uint8_t> mask(grid.cell_count(), 0);
  const std::vector<Light> lights = {test::light_at_cell({1, 1, 1}, {1, 0, 0}),
                                          test::light_at_cell({5, 5, 5}, {0, 1, 0}),
                                          test::light_at_cell({5, 5, 5}, {0, 0, 1})};
  {
    Device& device = device_under_test();
    const SimulationParams params = visibility_params(KernelKind::Contribution, 6, 0.9f, Storage::Float, 0.5f);
    test::Lockstep both(device, grid, mask, params, lights);
    Simulation& sim = both.sim;
    ReferenceSimulation& ref = both.ref;
    both.step(30);
    const auto nearest = sim.download_nearest();
    EXPECT_EQ(nearest[grid.index(5, 5, 5)], 1);
    EXPECT_EQ(nearest[grid.index(6, 6, 6)], 1);
    EXPECT_EQ(nearest[grid.index(0, 0, 0)], 0);
    expect_same(sim, ref, Storage::Float, device.info().name);
  }
}

/// One light at (2, 8, 8) and a solid plate at x = 5 covering j, k in [4, 12].
struct PlateScene {
  GridSpec grid = test::unit_grid({16, 17, 17});
  std::vector<std::uint8_t> mask;
  std::vector<Light> lights = {test::light_at_cell({2, 8, 8}, {10, 10, 10})};
  PlateScene() : mask(grid.cell_count(), 0) {
    for (int k = 4; k <= 12; ++k)
      for (int j = 4; j <= 12; ++j) mask[grid.index(5, j, k)] = 1;
  }
};

TEST_P(Visibility, CellsStraightBehindAPlateAreHiddenAndClearPathsStayVisible) {
  PlateScene scene;
  const GridSpec& grid = scene.grid;
  {
    Device& device = device_under_test();
    Simulation sim(device, grid, scene.mask, visibility_params(KernelKind::Final, 6, 0.99f, Storage::Float, 0.5f));
    sim.set_lights(scene.lights);
    sim.reset();
    sim.step(80);
    const auto v = sim.download_visibility();
    const auto nearest = sim.download_nearest();
    // Straight behind the plate along the light's row: V = 0 exactly.
    for (int i = 6; i < 16; ++i) EXPECT_EQ(v[grid.index(i, 8, 8)], 0.0f) << i;
    // Solid cells are 0.
    EXPECT_EQ(v[grid.index(5, 8, 8)], 0.0f);
    // Everything on the light's side of the plate, and along clear axis paths past its edges, sees the light.
    for (int i = 0; i < 5; ++i)
      for (int j = 0; j < 17; ++j) EXPECT_EQ(v[grid.index(i, j, 8)], 1.0f) << i << "," << j;
    for (int k = 0; k < 17; ++k) EXPECT_EQ(v[grid.index(2, 8, k)], 1.0f);
    // Behind the plate's edge the shadow is soft: strictly between 0 and 1.
    const float edge = v[grid.index(10, 13, 8)];
    EXPECT_GT(edge, 0.0f);
    EXPECT_LT(edge, 1.0f);
    for (std::size_t c = 0; c < grid.cell_count(); ++c) EXPECT_EQ(nearest[c], 0);
    // V is a convex combination of values in [0, 1]; its weights |d_a| / s may sum to 1 plus a rounding.
    for (float x : v) {
      EXPECT_GE(x, 0.0f);
      EXPECT_LE(x, 1.0f + 1e-6f);
    }
  }
}

TEST_P(Visibility, ThresholdZeroLeavesTheLightUnchanged) {
  PlateScene scene;
  {
    Device& device = device_under_test();
    for (KernelKind kernel : {KernelKind::Blur, KernelKind::Contribution, KernelKind::Final}) {
      SimulationParams without =
          visibility_params(kernel, 18, kernel == KernelKind::Blur ? 1.0f : 0.98f, Storage::Float, 0.0f);
      without.visibility = false;
      const SimulationParams with = visibility_params(kernel, 18, without.preservation, Storage::Float, 0.0f);
      Simulation a(device, scene.grid, scene.mask, without);
      Simulation b(device, scene.grid, scene.mask, with);
      for (Simulation* s : {&a, &b}) {
        s->set_lights(scene.lights);
        s->reset();
        s->step(40);
      }
      EXPECT_EQ(a.download_light(), b.download_light()) << to_string(kernel);
      // And with the default threshold the extension does darken the cells behind the plate.
      Simulation c(device, scene.grid, scene.mask,
                   visibility_params(kernel, 18, without.preservation, Storage::Float, 0.5f));
      c.set_lights(scene.lights);
      c.reset();
      c.step(40);
      const std::size_t behind = scene.grid.index(7, 8, 8);
      EXPECT_LT(c.download_light()[behind * 3], a.download_light()[behind * 3]) << to_string(kernel);
    }
  }
}

TEST_P(Visibility, NearestLightsAndShadowsFollowAMovingLight) {
  // After a move, a simulation reaches the same nearest lights and V as one started with the light there,
  // within a bounded number of updates: the nearest-light front and V both move one cell per update, so
  // twice the grid's L1 diameter is enough.
  PlateScene scene;
  const GridSpec& grid = scene.grid;
  const int bound = 2 * (grid.dims.x + grid.dims.y + grid.dims.z);
  std::vector<Light> moved = {test::light_at_cell({13, 3, 9}, {10, 10, 10})};
  {
    Device& device = device_under_test();
    const SimulationParams params = visibility_params(KernelKind::Final, 6, 0.98f, Storage::Float, 0.5f);
    Simulation sim(device, grid, scene.mask, params);
    sim.set_lights(scene.lights);
    sim.reset();
    sim.step(bound);
    const auto before = sim.download_visibility();
    sim.set_lights(moved);
    sim.step(bound);
    Simulation fresh(device, grid, scene.mask, params);
    fresh.set_lights(moved);
    fresh.reset();
    fresh.step(2 * bound);
    EXPECT_EQ(sim.download_nearest(), fresh.download_nearest());
    EXPECT_EQ(sim.download_visibility(), fresh.download_visibility());
    // The old shadow is gone: the cell behind the plate from the old position now sees the moved light.
    EXPECT_EQ(before[grid.index(8, 8, 8)], 0.0f);
    EXPECT_GT(sim.download_visibility()[grid.index(8, 8, 8)], 0.5f);
  }
}

TEST_P(Visibility, HiddenNearestLightDarkensACellAFartherLightCouldSee) {
  // The documented limitation (docs/method.md section 5, thesis 4.3): only the nearest light decides visibility.
  // Light 0 sits close behind a plate from cell X; light 1 is farther from X but in plain view. X is dark.
  const GridSpec grid = test::unit_grid({20, 9, 9});
  std::vector<std::uint8_t> mask(grid.cell_count(), 0);
  for (int k = 1; k <= 7; ++k)
    for (int j = 1; j <= 7; ++j) mask[grid.index(8, j, k)] = 1;
  const std::vector<Light> lights = {test::light_at_cell({6, 4, 4}, {5, 5, 5}),
                                          test::light_at_cell({19, 4, 4}, {5, 5, 5})};
  const std::size_t x = grid.index(11, 4, 4);  // 5 cells from light 0 (behind the plate), 8 from light 1 (clear)
  {
    Device& device = device_under_test();
    Simulation sim(device, grid, mask, visibility_params(KernelKind::Final, 6, 0.99f, Storage::Float, 0.5f));
    sim.set_lights(lights);
    sim.reset();
    sim.step(120);
    EXPECT_EQ(sim.download_nearest()[x], 0);
    EXPECT_EQ(sim.download_visibility()[x], 0.0f);
    EXPECT_EQ(sim.download_light()[x * 3], 0.0f) << "the cell is dark although light 1 sees it";
    // Without the extension the cell is lit.
    SimulationParams plain = visibility_params(KernelKind::Final, 6, 0.99f, Storage::Float, 0.5f);
    plain.visibility = false;
    Simulation without(device, grid, mask, plain);
    without.set_lights(lights);
    without.reset();
    without.step(120);
    EXPECT_GT(without.download_light()[x * 3], 0.1f);
  }
}

TEST_P(Visibility, SwitchingTheExtensionAtRunTimeMatchesReference) {
  const GridSpec grid = test::unit_grid({10, 10, 10});
  const auto mask = test::random_mask(grid, 0.2, 12);
  const auto lights = test::random_lights(grid, 6);
  {
    Device& device = device_under_test();
    SimulationParams params = visibility_params(KernelKind::Final, 6, 0.97f, Storage::Float, 0.5f);
    params.visibility = false;
    test::Lockstep both(device, grid, mask, params, lights);
    Simulation& sim = both.sim;
    ReferenceSimulation& ref = both.ref;
    both.step(10);
    params.visibility = true;
    both.set_params(params);
    both.step(10);
    params.storage = Storage::Half;
    params.visibility_threshold = 0.8f;
    both.set_params(params);
    both.step(10);
    expect_same(sim, ref, Storage::Half, device.info().name);
  }
}

TEST(VisibilityParams, ThresholdOutsideZeroToOneIsRefused) {
  SimulationParams p;
  p.visibility = true;
  p.visibility_threshold = 1.5f;
  EXPECT_THROW(p.validate(), UsageError);
  p.visibility_threshold = -0.1f;
  EXPECT_THROW(p.validate(), UsageError);
}

}  // namespace
}  // namespace irvol
