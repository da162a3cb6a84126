// irvol::Volume, the library's face: the default engine, each engine equal to the same engine built by hand,
// a light moved equal to a fresh volume with the light there, engines switched equal to fresh volumes, and the
// combinations that cannot run refused by name.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "irvol/error.hpp"
#include "irvol/gather.hpp"
#include "irvol/scene.hpp"
#include "irvol/surface_sources.hpp"
#include "irvol/volume.hpp"
#include "irvol/voxelize.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

VolumeSetup small_setup(Engine engine) {
  VolumeSetup setup;
  setup.resolution = 16;
  setup.engine = engine;
  setup.diffusion.preservation = default_preservation(setup.sources);
  return setup;
}

/// Largest |a - b| over the largest |b|: 0 for equal arrays.
float relative_difference(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  float largest = 0.0f, difference = 0.0f;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    largest = std::max(largest, std::fabs(b[i]));
    difference = std::max(difference, std::fabs(a[i] - b[i]));
  }
  return largest > 0.0f ? difference / largest : difference;
}

/// Points in front of the corridor's floor and walls, with their normals: where compare and the renderer read.
void sample_points(const GridSpec& grid, std::vector<glm::vec3>& points, std::vector<glm::vec3>& normals) {
  const glm::vec3 lo = grid.grid_to_world * glm::vec4(1.5f, 1.5f, 1.5f, 1.0f);
  const glm::vec3 hi = grid.grid_to_world * glm::vec4(glm::vec3(grid.dims) - 1.5f, 1.0f);
  for (int i = 0; i < 8; ++i) {
    const float t = (static_cast<float>(i) + 0.5f) / 8.0f;
    points.push_back({lo.x + t * (hi.x - lo.x), lo.y, lo.z + t * (hi.z - lo.z)});
    normals.push_back({0.0f, 1.0f, 0.0f});
    points.push_back({lo.x, lo.y + t * (hi.y - lo.y), lo.z + (1.0f - t) * (hi.z - lo.z)});
    normals.push_back({1.0f, 0.0f, 0.0f});
  }
}

IRVOL_DEVICE_TEST_SUITE(VolumeOnDevice);

// The default engine is the gather, and the Volume runs it exactly as the engine built by hand from the same
// scene, grid and surface cells: the same field, bit for bit, and the same lookups.
TEST_P(VolumeOnDevice, GatherIsTheDefaultAndEqualsItsEngineBuiltByHand) {
  Device& device = device_under_test();
  EXPECT_EQ(VolumeSetup{}.engine, Engine::Gather);
  const Scene scene = load_scene("builtin:corridor");
  Volume volume(scene, device, small_setup(Engine::Gather));
  ASSERT_EQ(volume.engine(), Engine::Gather);
  ASSERT_NE(volume.gather(), nullptr);
  EXPECT_EQ(volume.diffusion(), nullptr) << "a gather volume builds no diffusion";
  const VolumeRun run = volume.settle(kGatherDefaultTolerance, 200);
  EXPECT_TRUE(run.convergence.converged);

  const GridSpec grid = fit_grid(scene.bounds(), 16);
  const std::vector<std::uint8_t> solid = voxelize_on_device(device, scene, grid);
  ASSERT_EQ(solid, volume.solid());
  SurfaceSources sources(device, scene, grid, solid);
  sources.set_lights(direct_lights(scene, grid));
  GatherVolume by_hand(device, grid, solid, sources.cells(), GatherOptions{});
  by_hand.set_direct(sources.direct());
  const ConvergenceReport settled = by_hand.settle(kGatherDefaultTolerance, 200);
  EXPECT_EQ(settled.updates, run.convergence.updates);
  EXPECT_EQ(volume.gather()->download_planes(), by_hand.download_planes());
  EXPECT_EQ(volume.mean_irradiance(), by_hand.download_mean_irradiance());

  std::vector<glm::vec3> points, normals;
  sample_points(grid, points, normals);
  EXPECT_EQ(volume.irradiance(points, normals), by_hand.lookup(points, normals));
  EXPECT_EQ(volume.plain_irradiance(points, normals), by_hand.lookup(points, normals, 0.0f));
  EXPECT_NE(volume.summary(run).find("gather volume"), std::string::npos) << volume.summary(run);
}

// A light moved in a volume, then settled, equals a fresh volume made with the light there: exactly when the bounce
// light restarts, and within the settle tolerance's reach when it is kept (it converges to the same solution).
TEST_P(VolumeOnDevice, MovedLightEqualsAFreshVolume) {
  Device& device = device_under_test();
  const Scene scene = load_scene("builtin:corridor");
  ASSERT_FALSE(scene.lights.empty());
  std::vector<Light> moved = scene.lights;
  moved[0].position += 0.2f * scene.bounds().extent() * glm::vec3(1.0f, 0.0f, 0.5f);
  Scene moved_scene = scene;
  moved_scene.lights = moved;
  Volume fresh(moved_scene, device, small_setup(Engine::Gather));
  fresh.settle(1e-6f, 400);

  for (const bool keep_indirect : {false, true}) {
    SCOPED_TRACE(keep_indirect ? "bounce light kept" : "bounce light restarted");
    Volume volume(scene, device, small_setup(Engine::Gather));
    volume.settle(1e-6f, 400);
    const std::vector<float> before = volume.mean_irradiance();
    volume.set_lights(moved, keep_indirect);
    const VolumeRun run = volume.settle(1e-6f, 400);
    EXPECT_TRUE(run.convergence.converged);
    EXPECT_GT(relative_difference(before, fresh.mean_irradiance()), 1e-3f) << "the light must have moved";
    if (keep_indirect) {
      EXPECT_LT(relative_difference(volume.mean_irradiance(), fresh.mean_irradiance()), 1e-4f);
    } else {
      EXPECT_EQ(volume.gather()->download_planes(), fresh.gather()->download_planes());
    }
  }
}

// Switching engines (and back) keeps the grid and surface cells and equals fresh volumes of each engine.
TEST_P(VolumeOnDevice, ReconfiguredEnginesEqualFreshVolumes) {
  Device& device = device_under_test();
  const Scene scene = load_scene("builtin:corridor");
  Volume fresh_gather(scene, device, small_setup(Engine::Gather));
  fresh_gather.settle(kGatherDefaultTolerance, 200);
  Volume fresh_diffusion(scene, device, small_setup(Engine::Diffusion));
  fresh_diffusion.settle(0.0f, 64);

  Volume volume(scene, device, small_setup(Engine::Gather));
  volume.settle(kGatherDefaultTolerance, 200);
  volume.reconfigure(small_setup(Engine::Diffusion));
  ASSERT_EQ(volume.engine(), Engine::Diffusion);
  const VolumeRun diffused = volume.settle(0.0f, 64);
  EXPECT_EQ(diffused.convergence.updates, 64);
  EXPECT_EQ(volume.mean_irradiance(), fresh_diffusion.mean_irradiance());
  EXPECT_NE(volume.summary(diffused).find("diffusion, 64 updates"), std::string::npos) << volume.summary(diffused);

  volume.reconfigure(small_setup(Engine::Gather));
  volume.settle(kGatherDefaultTolerance, 200);
  EXPECT_EQ(volume.gather()->download_planes(), fresh_gather.gather()->download_planes());

  VolumeSetup other_grid = small_setup(Engine::Gather);
  other_grid.resolution = 20;
  EXPECT_THROW(volume.reconfigure(other_grid), UsageError);
  EXPECT_EQ(volume.engine(), Engine::Gather) << "a refused reconfiguration changes nothing";
}

// What cannot run is refused before any work, naming the option.
TEST(Volume, CombinationsThatCannotRunAreRefusedByName) {
  VolumeSetup gather_with_visibility;
  gather_with_visibility.diffusion.visibility = true;
  try {
    gather_with_visibility.validate();
    ADD_FAILURE() << "the gather volume with the visibility extension must be refused";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("--visibility"), std::string::npos) << e.what();
  }
  VolumeSetup held_surfaces_with_visibility;
  held_surfaces_with_visibility.engine = Engine::Diffusion;
  held_surfaces_with_visibility.diffusion.visibility = true;
  EXPECT_THROW(held_surfaces_with_visibility.validate(), UsageError);
  held_surfaces_with_visibility.sources = SourceModel::Lights;
  EXPECT_NO_THROW(held_surfaces_with_visibility.validate());
  VolumeSetup no_rays;
  no_rays.gather.surface_rays = 0;
  EXPECT_THROW(no_rays.validate(), UsageError);
  EXPECT_EQ(to_string(Engine::Gather), "gather");
  EXPECT_EQ(to_string(Engine::Diffusion), "diffusion");
}

}  // namespace
}  // namespace irvol
