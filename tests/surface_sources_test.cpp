// The surfaces source model (docs/method.md section 11): held cells, calibration and energy conservation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include <glm/geometric.hpp>

#include "irvol/grid.hpp"
#include "irvol/scene.hpp"
#include "irvol/simulation.hpp"
#include "irvol/surface_sources.hpp"
#include "irvol/surfaces.hpp"
#include "irvol/voxelize.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

/// A closed box [0, 1]^3 of one material, wound to face inwards (counter-clockwise seen from inside).
Scene closed_box(const glm::vec3& albedo) {
  Scene scene;
  scene.name = "closed box";
  scene.materials.push_back({"walls", albedo, glm::vec3(0.0f), false});
  for (int c = 0; c < 8; ++c) {
    scene.positions.emplace_back((c & 1) ? 1.0f : 0.0f, (c & 2) ? 1.0f : 0.0f, (c & 4) ? 1.0f : 0.0f);
  }
  // Each face as four corners counter-clockwise seen from outside; reversed, they face inwards.
  const int faces[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (const auto& f : faces) {
    const std::uint32_t a = static_cast<std::uint32_t>(f[0]), b = static_cast<std::uint32_t>(f[1]),
                        c = static_cast<std::uint32_t>(f[2]), d = static_cast<std::uint32_t>(f[3]);
    scene.indices.insert(scene.indices.end(), {a, c, b, a, d, c});
    scene.triangle_material.insert(scene.triangle_material.end(), {0u, 0u});
  }
  return scene;
}

double mean_of(const std::vector<glm::vec3>& values, const std::vector<float>& areas, int channel) {
  double sum = 0.0, area = 0.0;
  for (std::size_t s = 0; s < values.size(); ++s) {
    sum += static_cast<double>(values[s][channel]) * areas[s];
    area += areas[s];
  }
  return sum / area;
}

TEST(HeldCells, EveryHeldCellIsOpenAndItsWeightsSumToOne) {
  const Scene scene = closed_box(glm::vec3(0.5f));
  const GridSpec grid = fit_grid(scene.bounds(), 18);
  ASSERT_EQ(grid.dims, glm::ivec3(18));
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells cells = find_surface_cells(scene, grid, solid);
  ASSERT_GT(cells.size(), 0u);
  const HeldCells held = held_cells_of(grid, solid, cells);
  ASSERT_GT(held.cells.size(), 0u);
  ASSERT_EQ(held.first.size(), held.cells.size() + 1);
  for (std::size_t h = 0; h < held.cells.size(); ++h) {
    if (h > 0) {
      EXPECT_LT(held.cells[h - 1], held.cells[h]);
    }
    EXPECT_EQ(solid[static_cast<std::size_t>(held.cells[h])], 0);
    // A cell held by surfaces has weights summing to 1; the outermost layer's other open cells (the black outside)
    // have none. The box is closed and inside the padding, so no held cell is both.
    const auto c = static_cast<std::size_t>(held.cells[h]);
    const int i = static_cast<int>(c % 18), j = static_cast<int>(c / 18 % 18), k = static_cast<int>(c / 324);
    const bool outermost = i == 0 || j == 0 || k == 0 || i == 17 || j == 17 || k == 17;
    double total = 0.0;
    for (std::uint32_t e = held.first[h]; e < held.first[h + 1]; ++e) total += held.weight[e];
    EXPECT_NEAR(total, outermost ? 0.0 : 1.0, 1e-6) << "cell " << c;
  }
  // A uniform radiosity is held unchanged, the outside at 0.
  const Injection injection = held_injection(held, std::vector<glm::vec3>(cells.size(), glm::vec3(2.0f, 1.0f, 0.5f)));
  std::size_t inside = 0;
  for (const glm::vec3& c : injection.colors) {
    if (c == glm::vec3(0.0f)) continue;
    ++inside;
    EXPECT_NEAR(c.x, 2.0f, 1e-5f);
    EXPECT_NEAR(c.y, 1.0f, 1e-5f);
    EXPECT_NEAR(c.z, 0.5f, 1e-5f);
  }
  // Inside the box: the layer of open cells along the walls (14^3 open cells less the 12^3 not touching a wall),
  // none behind the walls (they face inwards).
  EXPECT_EQ(inside, 14u * 14u * 14u - 12u * 12u * 12u);
}

IRVOL_DEVICE_TEST_SUITE(SurfaceSourceModel);

// Calibration: inside a closed box whose walls all have radiosity B, the irradiance the volume gives a wall is B.
// With f = 1 the contribution kernel makes every open cell the held value; with the default f = 0.999 a lookup
// 1.5 cells in front of a wall loses about one step of preservation.
TEST_P(SurfaceSourceModel, UniformRadiosityGivesThatIrradianceEverywhere) {
  Device& device = device_under_test();
  const Scene scene = closed_box(glm::vec3(0.5f));
  const GridSpec grid = fit_grid(scene.bounds(), 24);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells cells = find_surface_cells(scene, grid, solid);
  const HeldCells held = held_cells_of(grid, solid, cells);
  const glm::vec3 b(3.0f, 2.0f, 1.0f);
  for (const float f : {1.0f, 0.999f}) {
    SCOPED_TRACE(f);
    SimulationParams params;
    params.kernel = KernelKind::Final;
    params.preservation = f;
    Simulation sim(device, grid, solid, params);
    sim.set_held_cells(held_injection(held, std::vector<glm::vec3>(cells.size(), b)));
    sim.reset();
    sim.run_until_converged(1e-6f, 5000);
    LookupOptions lookup;
    lookup.normal_aware = true;
    lookup.normal_offset_cells = 1.5f;
    const std::vector<glm::vec3> e = sim.lookup(cells.position, cells.normal, lookup);
    const float tolerance = f == 1.0f ? 1e-4f : 0.01f;
    for (std::size_t s = 0; s < e.size(); ++s) {
      ASSERT_NEAR(e[s].x / b.x, 1.0f, tolerance) << "surface cell " << cells.cells[s];
      ASSERT_NEAR(e[s].y / b.y, 1.0f, tolerance) << "surface cell " << cells.cells[s];
      ASSERT_NEAR(e[s].z / b.z, 1.0f, tolerance) << "surface cell " << cells.cells[s];
    }
  }
}

// Energy conservation: in a closed box of uniform albedo rho, all the reflected light lands on the walls again,
// so the mean irradiance with all bounces is E_direct / (1 - rho). The volume's transport alone weighs the walls
// by their harmonic measure seen from the reach points, not by area (+4 %, +7 %, +11 % for rho 0.3, 0.5, 0.7 with
// f = 1); the power balance takes that out (measured within 0.05 % at 32 and 64 cells: docs/accuracy.md), hence
// 0.5 %. Every surface cell of a closed box is wholly enclosed.
TEST_P(SurfaceSourceModel, ClosedBoxOfUniformAlbedoConservesEnergy) {
  Device& device = device_under_test();
  const glm::vec3 rho(0.3f, 0.5f, 0.7f);
  Scene scene = closed_box(rho);
  Light light;
  light.position = {0.37f, 0.61f, 0.45f};
  light.color = glm::vec3(1.0f);
  scene.lights.push_back(light);
  const GridSpec grid = fit_grid(scene.bounds(), 24);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  SimulationParams params;
  params.kernel = KernelKind::Final;
  params.preservation = default_preservation(SourceModel::Surfaces);
  ASSERT_EQ(params.preservation, 1.0f);
  Simulation sim(device, grid, solid, params);
  SurfaceSources sources(device, scene, grid, solid);
  sources.set_lights(direct_lights(scene, grid));
  sources.hold_in(sim);
  sim.reset();
  BounceOptions options;  // all bounces, by continuous feedback, balanced
  const BounceReport report = run_bounces(sim, sources, options, 1e-6f, 20000);
  EXPECT_TRUE(report.converged) << report.updates << " updates";
  EXPECT_TRUE(report.balanced) << report.rebalances << " balances";
  EXPECT_GT(report.rebalances, 0);
  const SurfaceCells& cells = sources.cells();
  ASSERT_EQ(sources.enclosure().size(), cells.size());
  for (std::size_t s = 0; s < cells.size(); ++s) ASSERT_EQ(sources.enclosure()[s], 1.0f) << "surface cell " << s;
  // The irradiance the surface cells last received (the last balance's, fed back).
  std::vector<glm::vec3> total(cells.size());
  for (std::size_t s = 0; s < cells.size(); ++s) total[s] = sources.direct()[s] + sources.indirect()[s];
  for (int c = 0; c < 3; ++c) {
    const double direct = mean_of(sources.direct(), cells.area, c);
    const double expected = direct / (1.0 - rho[c]);
    EXPECT_NEAR(mean_of(total, cells.area, c) / expected, 1.0, 0.005)
        << "channel " << c << ", gathers " << report.gathers << ", balance " << report.balance[c];
  }
  // The volume holds the balance times the radiosity: the received power is what the walls send, all of it.
  double received = 0.0, sent = 0.0;
  for (std::size_t s = 0; s < cells.size(); ++s) {
    const glm::vec3& e = sources.indirect()[s];
    const glm::vec3& b = sources.radiosity()[s];
    received += (static_cast<double>(e.x) + e.y + e.z) * cells.area[s];
    sent += (static_cast<double>(b.x) + b.y + b.z) * cells.area[s];
  }
  EXPECT_NEAR(received / sent, 1.0, 0.005);
  // The first bounce reflects albedo x direct.
  double first = 0.0;
  for (std::size_t s = 0; s < cells.size(); ++s) {
    const glm::vec3 r = cells.albedo[s] * sources.direct()[s];
    first += (static_cast<double>(r.x) + r.y + r.z) * cells.area[s];
  }
  EXPECT_NEAR(sources.first_bounce_power() / first, 1.0, 1e-9);
}

// A scene lit from behind every surface: nothing is reflected, and the model says so by a zero first bounce.
TEST_P(SurfaceSourceModel, LightBehindEverySurfaceReflectsNothing) {
  Device& device = device_under_test();
  Scene scene = closed_box(glm::vec3(0.5f));
  Light light;
  light.position = {3.0f, 0.5f, 0.5f};  // outside the box: every wall faces inwards, away from it
  light.color = glm::vec3(1.0f);
  scene.lights.push_back(light);
  const GridSpec grid = fit_grid(scene.bounds(), 16);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  SurfaceSources sources(device, scene, grid, solid);
  sources.set_lights(direct_lights(scene, grid));
  EXPECT_EQ(sources.first_bounce_power(), 0.0);
}

}  // namespace
}  // namespace irvol
