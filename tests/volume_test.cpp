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
/// The Cornell box with a block on a turning arm: a parent node at `parent` (in units of the box's extent from its
/// centre) turned by `turn` radians about the vertical, holding the block (0.12 wide) at its own offset; the scene's
/// other nodes stay.
Scene cornell_with_block(const glm::vec3& parent, float turn) {
  Scene scene = builtin_scene("cornell");
  const glm::vec3 extent = scene.bounds().extent();
  const glm::vec3 centre = scene.bounds().lo + 0.5f * extent;
  const float half = 0.06f * std::max({extent.x, extent.y, extent.z});
  const glm::vec3 child_offset(0.1f * extent.x, 0.0f, 0.0f);
  const float c = std::cos(turn), s = std::sin(turn);
  const auto place = [&](const glm::vec3& local) {
    const glm::vec3 p = local + child_offset;  // the child's offset from its parent
    return centre + parent * extent + glm::vec3(c * p.x + s * p.z, p.y, -s * p.x + c * p.z);
  };
  const std::size_t first = scene.positions.size();
  append_box(scene, glm::vec3(-half), glm::vec3(half), 0);
  for (std::size_t v = first; v < scene.positions.size(); ++v) scene.positions[v] = place(scene.positions[v]);
  return scene;
}

void expect_same_surface_cells(const SurfaceCells& a, const SurfaceCells& b) {
  EXPECT_EQ(a.cells, b.cells);
  EXPECT_EQ(a.albedo, b.albedo);
  EXPECT_EQ(a.emission, b.emission);
  EXPECT_EQ(a.normal, b.normal);
  EXPECT_EQ(a.position, b.position);
  EXPECT_EQ(a.area, b.area);
  EXPECT_EQ(a.double_sided, b.double_sided);
  EXPECT_EQ(a.open_faces, b.open_faces);
  EXPECT_EQ(a.occluder_planes, b.occluder_planes);
  EXPECT_EQ(a.edge_normal, b.edge_normal);
  EXPECT_EQ(a.edge_position, b.edge_position);
}

// A block carried by a turning, moving parent node through the Cornell box, pose after pose: after each update the
// grid, the surface cells, their direct light and the ray tables equal a fresh volume's at the same pose bit for
// bit, with only a small share of the rays traced again; settled, the field equals the fresh settle within 1e-3 of
// its largest value. With the interior filled and the CPU voxelizer too, and the diffusion carries on.
TEST_P(VolumeOnDevice, MovedGeometryEqualsAFreshVolumeAtEveryPose) {
  Device& device = device_under_test();
  const std::vector<std::pair<glm::vec3, float>> poses = {{{0.0f, 0.0f, 0.0f}, 0.0f},
                                                          {{0.06f, 0.0f, 0.0f}, 0.0f},
                                                          {{0.05f, 0.02f, -0.04f}, 0.4f},
                                                          {{0.05f, 0.02f, -0.04f}, 0.4f},
                                                          {{-0.1f, -0.05f, 0.08f}, 1.2f}};
  Bounds bounds = builtin_scene("cornell").bounds();
  for (const auto& pose : poses) {
    const Bounds b = cornell_with_block(pose.first, pose.second).bounds();
    bounds.add(b.lo);
    bounds.add(b.hi);
  }
  struct Case {
    const char* name;
    bool fill_interior;
    Voxelizer voxelizer;
    bool empty_space_skipping;  // the march's clearance field updated in the changed boxes
  };
  for (const Case& c : {Case{"device voxelizer", false, Voxelizer::Device, false},
                        Case{"filled, cpu voxelizer", true, Voxelizer::Cpu, false},
                        Case{"device voxelizer, empty-space skipping", false, Voxelizer::Device, true}}) {
    SCOPED_TRACE(c.name);
    VolumeSetup setup;
    setup.resolution = 28;
    setup.bounds = bounds;
    setup.fill_interior = c.fill_interior;
    setup.voxelizer = c.voxelizer;
    setup.gather.surface_rays = 24;
    setup.gather.probe_rays = 24;
    setup.gather.empty_space_skipping = c.empty_space_skipping;
    Volume volume(cornell_with_block(poses[0].first, poses[0].second), device, setup);
    volume.settle(1e-5f, 300);
    for (std::size_t p = 1; p < poses.size(); ++p) {
      SCOPED_TRACE("pose " + std::to_string(p));
      const Scene posed = cornell_with_block(poses[p].first, poses[p].second);
      const GeometryUpdate update = volume.update_geometry(posed);
      volume.advance(1);
      Volume fresh(posed, device, setup);
      ASSERT_EQ(volume.grid().dims, fresh.grid().dims);
      EXPECT_EQ(volume.solid(), fresh.solid());
      expect_same_surface_cells(volume.surfaces()->cells(), fresh.surfaces()->cells());
      EXPECT_EQ(volume.surfaces()->direct(), fresh.surfaces()->direct());
      const GatherRays& a = volume.gather()->rays();
      const GatherRays& b = fresh.gather()->rays();
      EXPECT_EQ(a.probe_cells, b.probe_cells);
      EXPECT_EQ(a.fill_cells, b.fill_cells);
      EXPECT_EQ(a.surface_hits, b.surface_hits);
      EXPECT_EQ(a.probe_hits, b.probe_hits);
      EXPECT_EQ(a.surface_at, b.surface_at);
      EXPECT_EQ(update.rays, a.surface_hits.size() + a.probe_hits.size());
      if (p == 3) {  // the same pose again: nothing moved
        EXPECT_EQ(update.triangles_moved, 0u);
        EXPECT_EQ(update.rays_traced, 0u);
      } else {
        EXPECT_EQ(update.triangles_moved, 12u);
        EXPECT_GT(update.cells_changed, 0u);
        EXPECT_GT(update.rays_traced, 0u);
        EXPECT_LT(update.rays_traced, update.rays / 2) << "most rays must keep their hit";
      }
      if (p + 1 == poses.size()) {
        volume.settle(1e-6f, 400);
        fresh.settle(1e-6f, 400);
        EXPECT_LT(relative_difference(volume.gather()->download_field(), fresh.gather()->download_field()), 1e-3f);
      }
    }
  }
  // The diffusion carries on over the changed mask.
  VolumeSetup diffusion;
  diffusion.resolution = 20;
  diffusion.bounds = bounds;
  diffusion.engine = Engine::Diffusion;
  diffusion.diffusion.preservation = default_preservation(diffusion.sources);
  Volume volume(cornell_with_block(poses[0].first, poses[0].second), device, diffusion);
  volume.settle(0.0f, 40);
  const Scene last = cornell_with_block(poses.back().first, poses.back().second);
  volume.update_geometry(last);
  EXPECT_EQ(volume.solid(), Volume(last, device, diffusion).solid());
  EXPECT_EQ(volume.diffusion()->solid(), volume.solid());
  volume.settle(0.0f, 40);
  for (const float v : volume.mean_irradiance()) ASSERT_TRUE(std::isfinite(v) && v >= 0.0f);
}

// What cannot move is refused by name: another scene's triangles or materials.
TEST_P(VolumeOnDevice, UpdateGeometryRefusesAnotherScene) {
  Device& device = device_under_test();
  VolumeSetup setup;
  setup.resolution = 12;
  Volume volume(cornell_with_block({0.0f, 0.0f, 0.0f}, 0.0f), device, setup);
  try {
    volume.update_geometry(builtin_scene("cornell"));
    ADD_FAILURE() << "another scene was accepted";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("only positions and lights may change"), std::string::npos) << e.what();
  }
  Scene recoloured = cornell_with_block({0.0f, 0.0f, 0.0f}, 0.0f);
  recoloured.materials[0].base_color = glm::vec3(0.1f);
  EXPECT_THROW(volume.update_geometry(recoloured), UsageError);
}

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
