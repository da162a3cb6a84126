// Radiosity reference: analytic form factors (Howell's catalogue), the point, spot and directional light terms,
// emissive surfaces, double-sided surfaces, energy balance in closed boxes, shadowing, the patch layout, and
// the comparison metrics.
#include <algorithm>
#include <cmath>
#include <iostream>
#include <numeric>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>

#include "irvol/compare.hpp"
#include "irvol/error.hpp"
#include "irvol/pathtrace.hpp"
#include "irvol/radiosity.hpp"
#include "test_scenes.hpp"

namespace irvol {
namespace {

constexpr double kPi = 3.14159265358979323846;

using test::add_quad;

/// The same, wound so that its normal faces `towards`.
void add_quad_facing(Scene& scene, glm::vec3 a, glm::vec3 b, glm::vec3 c, glm::vec3 d, glm::vec3 towards,
                     std::uint32_t material = 0) {
  if (glm::dot(glm::cross(b - a, c - a), towards - a) < 0.0f) std::swap(b, d);
  add_quad(scene, a, b, c, d, material);
}

/// The six faces of the box [lo, hi], facing inwards (a room) or outwards (a block).
void add_box(Scene& scene, glm::vec3 lo, glm::vec3 hi, bool inwards) {
  const glm::vec3 centre = (lo + hi) * 0.5f;
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    for (float side : {lo[axis], hi[axis]}) {
      glm::vec3 corners[4];
      for (int k = 0; k < 4; ++k) {
        corners[k][axis] = side;
        corners[k][u] = (k == 1 || k == 2) ? hi[u] : lo[u];
        corners[k][v] = (k >= 2) ? hi[v] : lo[v];
      }
      const glm::vec3 face_centre = (corners[0] + corners[2]) * 0.5f;
      add_quad_facing(scene, corners[0], corners[1], corners[2], corners[3],
                      inwards ? centre : 2.0f * face_centre - centre);
    }
  }
}

void add_closed_box(Scene& scene, glm::vec3 lo, glm::vec3 hi) { add_box(scene, lo, hi, true); }

Scene with_material(glm::vec3 albedo) {
  Scene scene;
  scene.name = "test";
  scene.materials.push_back({"m", albedo});
  return scene;
}

/// F from the patches of quad A (the first two triangles) to those of quad B (the next two), area-weighted.
double quad_to_quad_form_factor(const Scene& scene, float patch_size, int k) {
  const std::vector<Patch> patches = make_patches(scene, patch_size);
  double area_a = 0.0, sum = 0.0;
  for (const Patch& from : patches) {
    if (from.triangle >= 2) continue;
    area_a += from.area;
    for (const Patch& to : patches) {
      if (to.triangle < 2) continue;
      sum += from.area * estimate_form_factor(from, to, k, nullptr);
    }
  }
  return sum / area_a;
}

// Howell's catalogue, C-11 (parallel opposed squares, side 1, distance 1): 0.19982.
// The estimator's only error here is the quadrature over the shooter (the inner integral is exact). Measured:
// +0.64 % with each square two patches of 4 x 4 samples, +0.07 % with patches a quarter of the distance and
// 2 x 2 samples. Asserted: 1 % and 0.2 %.
TEST(FormFactor, ParallelOpposedUnitSquares) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad_facing(scene, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0.5f, 0.5f, 1});  // z = 0, facing +z
  add_quad_facing(scene, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}, {0.5f, 0.5f, 0});  // z = 1, facing -z
  const double coarse = quad_to_quad_form_factor(scene, 2.0f, 4);
  const double fine = quad_to_quad_form_factor(scene, 0.25f, 2);
  std::cout << "parallel squares: " << coarse << " (whole squares, 4 x 4 samples), " << fine
            << " (patches of 1/4, 2 x 2 samples); Howell 0.19982\n";
  EXPECT_NEAR(coarse, 0.19982, 0.01 * 0.19982);
  EXPECT_NEAR(fine, 0.19982, 0.002 * 0.19982);
}

// Howell C-14 (perpendicular squares with a common edge, side 1): 0.20004. The integrand is bounded (at
// most 1/2 at the common edge) but steep there. Measured: -0.07 % with patches of 1/2, -0.003 % with patches
// of 1/8 (2 x 2 samples). Asserted: 1 % and 0.1 %.
TEST(FormFactor, PerpendicularUnitSquaresWithCommonEdge) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad_facing(scene, {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}, {0.5f, 1, 0.5f});  // y = 0, facing +y
  add_quad_facing(scene, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0.5f, 0.5f, 1});  // z = 0, facing +z
  const double coarse = quad_to_quad_form_factor(scene, 0.5f, 2);
  const double fine = quad_to_quad_form_factor(scene, 0.125f, 2);
  std::cout << "perpendicular squares: " << coarse << " (patches of 1/2), " << fine
            << " (patches of 1/8), 2 x 2 samples; Howell 0.20004\n";
  EXPECT_NEAR(coarse, 0.20004, 0.01 * 0.20004);
  EXPECT_NEAR(fine, 0.20004, 0.001 * 0.20004);
}

TEST(FormFactor, ReciprocityAndBackFaces) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad_facing(scene, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1});
  add_quad_facing(scene, {0.2f, 0, 1}, {0.2f, 1, 1.5f}, {1.4f, 1, 1.2f}, {1.4f, 0, 0.8f}, {0.5f, 0.5f, 0});
  const std::vector<Patch> patches = make_patches(scene, 10.0f);
  ASSERT_EQ(patches.size(), 4u);
  const Patch& i = patches[0];
  const Patch& j = patches[3];
  const double fij = estimate_form_factor(i, j, 8, nullptr);
  const double fji = estimate_form_factor(j, i, 8, nullptr);
  ASSERT_GT(fij, 0.0);
  EXPECT_NEAR(i.area * fij, j.area * fji, 0.01 * i.area * fij);
  // A receiver seen from behind, and a receiver behind the shooter, get nothing.
  Patch flipped = j;
  std::swap(flipped.vertices[1], flipped.vertices[2]);
  flipped.normal = -flipped.normal;
  EXPECT_EQ(estimate_form_factor(i, flipped, 2, nullptr), 0.0);
  Patch behind = j;
  for (glm::vec3& v : behind.vertices) v.z = -v.z;
  behind.centre.z = -behind.centre.z;
  EXPECT_EQ(estimate_form_factor(i, behind, 2, nullptr), 0.0);
}

TEST(FormFactor, PointInsideClosedBoxSeesEverythingOnce) {
  // From any point inside a closed box, the form factors to its walls sum to 1: Lambert's integral is exact.
  Scene scene = with_material(glm::vec3(0.5f));
  add_closed_box(scene, glm::vec3(0.0f), glm::vec3(1.0f, 2.0f, 1.5f));
  const std::vector<Patch> patches = make_patches(scene, 0.3f);
  for (const Patch& p : patches) ASSERT_GT(glm::dot(p.normal, glm::vec3(0.5f, 1.0f, 0.75f) - p.centre), 0.0f);
  const glm::vec3 points[] = {{0.5f, 1.0f, 0.75f}, {0.1f, 0.2f, 1.4f}};
  const glm::vec3 normals[] = {glm::normalize(glm::vec3(1, 2, 3)), {0, 0, -1}};
  for (int t = 0; t < 2; ++t) {
    double sum = 0.0;
    for (const Patch& p : patches) sum += point_to_triangle_form_factor(points[t], normals[t], p.vertices);
    EXPECT_NEAR(sum, 1.0, 1e-6);  // float vertices
  }
}

TEST(DirectLight, SmallPatchGetsIntensityCosineOverDistanceSquared) {
  const glm::vec3 intensity(2.0f, 1.0f, 0.5f);
  const float r = 3.0f, theta = 0.6f;
  // A patch at the origin facing +z, 1e-3 on a side; the light at distance r, theta off its normal.
  Scene scene = with_material(glm::vec3(0.5f));
  const float h = 5e-4f;
  add_quad(scene, {-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0});
  const std::vector<Patch> patches = make_patches(scene, 1.0f);
  const glm::vec3 light(r * std::sin(theta), 0.0f, r * std::cos(theta));
  for (const Patch& p : patches) {
    const glm::vec3 e = direct_irradiance(p, light, intensity, 2, nullptr);
    const float expected = std::cos(theta) / (r * r);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(e[c], intensity[c] * expected, 1e-3f * intensity[c] * expected);
  }
  // Behind the patch: nothing.
  EXPECT_EQ(direct_irradiance(patches[0], -light, intensity, 2, nullptr), glm::vec3(0.0f));
}

TEST(DirectLight, TriangleSolidAnglesCoverTheSphere) {
  // The eight octant triangles of the unit octahedron, seen from its centre, are 4 pi / 8 each.
  const glm::vec3 x(1, 0, 0), y(0, 1, 0), z(0, 0, 1);
  EXPECT_NEAR(triangle_solid_angle(glm::vec3(0.0f), x, y, z), kPi / 2.0, 1e-9);
  EXPECT_NEAR(triangle_solid_angle(glm::vec3(0.0f), -x, -y, -z), kPi / 2.0, 1e-9);
  EXPECT_NEAR(triangle_solid_angle(glm::vec3(3, 0, 0), x, y, glm::vec3(0.0f)), 0.0, 1e-9);  // in its plane
}

TEST(Shadowing, PatchBehindAnOpaquePlateGetsNoDirectLight) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad_facing(scene, {-2, 0, -2}, {-2, 0, 2}, {2, 0, 2}, {2, 0, -2}, {0, 1, 0});  // floor, facing +y
  add_quad_facing(scene, {-0.5f, 1, -0.5f}, {-0.5f, 1, 0.5f}, {0.5f, 1, 0.5f}, {0.5f, 1, -0.5f}, {0, 2, 0});
  scene.lights.push_back({"above", {0.0f, 3.0f, 0.0f}, glm::vec3(1.0f)});
  const RayCaster caster(scene);
  const std::vector<Patch> patches = make_patches(scene, 0.2f);
  int shadowed = 0, lit = 0;
  for (const Patch& p : patches) {
    if (p.triangle >= 2) continue;  // the floor only
    const glm::vec3 e = direct_irradiance(p, scene.lights[0].position, scene.lights[0].color, 2, &caster);
    // The plate's shadow on the floor spans |x|, |z| < 0.75 (the light at 3, the plate at 1, half-width 0.5).
    const bool under = std::fabs(p.centre.x) < 0.6f && std::fabs(p.centre.z) < 0.6f;
    const bool clear = std::fabs(p.centre.x) > 0.9f || std::fabs(p.centre.z) > 0.9f;
    if (under) {
      EXPECT_EQ(e, glm::vec3(0.0f)) << "patch at " << p.centre.x << ", " << p.centre.z;
      ++shadowed;
    }
    if (clear) {
      EXPECT_GT(e.x, 0.0f);
      ++lit;
    }
  }
  EXPECT_GT(shadowed, 10);
  EXPECT_GT(lit, 10);
}

TEST(Radiosity, ClosedBoxBalancesEmittedAndAbsorbedPower) {
  const float rho = 0.5f;
  Scene scene = with_material(glm::vec3(rho));
  add_closed_box(scene, glm::vec3(0.0f), glm::vec3(1.0f));
  const float intensity = 1.5f;
  scene.lights.push_back({"light", {0.3f, 0.6f, 0.45f}, glm::vec3(intensity)});
  RadiosityOptions options;
  options.patch_size = 0.25f;
  options.tolerance = 0.01;
  const RadiositySolution s = solve_radiosity(scene, options);
  ASSERT_TRUE(s.converged);
  EXPECT_LT(s.unshot_fraction, 0.01);
  const double power = 4.0 * kPi * intensity;  // per channel
  EXPECT_NEAR(s.emitted_power, 3.0 * power, 1e-9 * power);
  glm::dvec3 received(0.0), direct(0.0);
  for (std::size_t p = 0; p < s.patches.size(); ++p) {
    ASSERT_EQ(s.patches[p].exposed_area, s.patches[p].area);  // nothing is inside anything here
    received += glm::dvec3(s.irradiance[p]) * static_cast<double>(s.patches[p].area);
    direct += glm::dvec3(s.direct[p]) * static_cast<double>(s.patches[p].area);
  }
  for (int c = 0; c < 3; ++c) {
    // The lights' power all lands (the solid angles of a closed surface sum to 4 pi).
    EXPECT_NEAR(direct[c], power, 1e-4 * power);
    // Absorbed plus still unshot is everything emitted; absorbed alone is within the tolerance of it.
    const double absorbed = (1.0 - rho) * received[c];
    EXPECT_NEAR(absorbed + s.unshot_power / 3.0, power, 1e-3 * power);
    EXPECT_GT(absorbed, (1.0 - options.tolerance) * power - 1e-3 * power);
    EXPECT_LE(absorbed, power * (1.0 + 1e-4));
    // Geometric series: total received is the direct power over (1 - rho), less what is unshot.
    EXPECT_NEAR(received[c], power / (1.0 - rho), 0.02 * power / (1.0 - rho));
  }
  EXPECT_GT(s.shots, 0);
  EXPECT_GT(s.rays, 0u);
}

TEST(Radiosity, BoxesInsideAClosedBoxKeepTheBalanceAndBuryWhatTheyCover) {
  // A closed room with a block standing on its floor and a block floating: the floor under the standing block
  // is inside closed geometry, so it is buried (no exposed area) and takes no part; the balance still holds.
  const float rho = 0.8f;
  Scene scene = with_material(glm::vec3(rho));
  add_closed_box(scene, glm::vec3(0.0f), glm::vec3(1.0f));
  const auto first_block = static_cast<std::uint32_t>(scene.triangle_count());
  add_box(scene, {0.3f, 0.0f, 0.3f}, {0.6f, 0.5f, 0.6f}, false);  // standing on the floor
  add_box(scene, {0.1f, 0.6f, 0.6f}, {0.3f, 0.8f, 0.9f}, false);  // floating
  scene.lights.push_back({"light", {0.8f, 0.8f, 0.2f}, glm::vec3(1.0f)});
  RadiosityOptions options;
  options.patch_size = 0.25f;
  const RadiositySolution s = solve_radiosity(scene, options);
  ASSERT_TRUE(s.converged);
  double absorbed = 0.0, direct = 0.0;
  int buried = 0, buried_floor = 0;
  for (std::size_t p = 0; p < s.patches.size(); ++p) {
    const Patch& patch = s.patches[p];
    absorbed += (1.0 - rho) * patch.exposed_area * (s.irradiance[p].x + s.irradiance[p].y + s.irradiance[p].z);
    direct += patch.exposed_area * (s.direct[p].x + s.direct[p].y + s.direct[p].z);
    if (patch.exposed_area == 0.0f) {
      ++buried;
      EXPECT_EQ(s.irradiance[p], glm::vec3(0.0f));
      // The floor under the standing block, and that block's bottom.
      if (patch.centre.y < 1e-3f) {
        ++buried_floor;
        EXPECT_TRUE(patch.centre.x > 0.3f && patch.centre.x < 0.6f && patch.centre.z > 0.3f && patch.centre.z < 0.6f)
            << patch.centre.x << ", " << patch.centre.z;
      }
    }
    float lo_x = 1.0f, hi_x = 0.0f, lo_z = 1.0f, hi_z = 0.0f;
    for (const glm::vec3& v : patch.vertices) {
      lo_x = std::min(lo_x, v.x), hi_x = std::max(hi_x, v.x), lo_z = std::min(lo_z, v.z), hi_z = std::max(hi_z, v.z);
    }
    const bool clear_of_block =
        hi_x <= 0.3f + 1e-4f || lo_x >= 0.6f - 1e-4f || hi_z <= 0.3f + 1e-4f || lo_z >= 0.6f - 1e-4f;
    if (patch.triangle < first_block && patch.centre.y < 1e-3f && clear_of_block) {
      EXPECT_EQ(patch.exposed_area, patch.area)
          << "open floor counted as buried " << patch.centre.x << " " << patch.centre.z;
    }
  }
  EXPECT_GT(buried_floor, 0);
  EXPECT_EQ(buried, buried_floor);  // the standing block's bottom faces out of the room: exposed, never lit
  std::cout << "boxes in a box: direct " << direct / s.emitted_power << ", absorbed + unshot "
            << (absorbed + s.unshot_power) / s.emitted_power << " of the emitted\n";
  // Measured: direct 0.9995, absorbed plus unshot 0.9939 of the emitted (the loss is at the block's shadow
  // edges and contact lines, over many bounces with rho = 0.8). Asserted: 0.2 % and 1.5 %.
  EXPECT_NEAR(direct / s.emitted_power, 1.0, 0.002);
  EXPECT_NEAR((absorbed + s.unshot_power) / s.emitted_power, 1.0, 0.015);
}

TEST(Radiosity, SlabsWallsAndTheirContactsKeepTheBalance) {
  // builtin:corridor is closed boxes that touch: a floor slab, a ceiling slab and walls standing between them, so
  // that faces lie on faces (a wall's top on the ceiling's underside). The slabs' faces under the walls are buried:
  // a probe there looking along a wall meets such coincident faces, and taking the ceiling's front for the wall's
  // back made probes inside the walls surfaces, sinks that took light and gave little back.
  const Scene scene = load_scene("builtin:corridor");
  RadiosityOptions options;
  options.patch_size = 1.0f;
  options.samples_per_side = 2;  // the fault shows at either; 2 x 2 costs less than half
  const RadiositySolution s = solve_radiosity(scene, options);
  ASSERT_TRUE(s.converged);
  EXPECT_TRUE(s.stored_couplings);
  double absorbed = 0.0, direct = 0.0;
  for (std::size_t p = 0; p < s.patches.size(); ++p) {
    const Patch& patch = s.patches[p];
    const glm::dvec3 e(s.irradiance[p]), d(s.direct[p]);
    absorbed += patch.exposed_area * glm::dot(glm::dvec3(1.0) - glm::dvec3(patch.albedo), e);
    direct += patch.exposed_area * (d.x + d.y + d.z);
  }
  std::cout << "corridor: direct " << direct / s.emitted_power << ", absorbed + unshot "
            << (absorbed + s.unshot_power) / s.emitted_power << " of the emitted\n";
  // Measured at 1 m patches, 2 x 2 samples: direct 0.9973, absorbed + unshot 0.9838 (0.9683 with the nearest face
  // alone deciding; 3 x 3 samples: 0.9978, and 0.9812). Asserted: 0.5 % and 2.5 %.
  EXPECT_NEAR(direct / s.emitted_power, 1.0, 0.005);
  EXPECT_NEAR((absorbed + s.unshot_power) / s.emitted_power, 1.0, 0.025);
}

TEST(Radiosity, StoredCouplingsAndCouplingsEstimatedPerShotGiveTheSameSolution) {
  const float rho = 0.6f;
  Scene scene = with_material(glm::vec3(rho));
  add_closed_box(scene, glm::vec3(0.0f), glm::vec3(1.0f));
  add_box(scene, {0.3f, 0.0f, 0.3f}, {0.6f, 0.5f, 0.6f}, false);
  scene.lights.push_back({"light", {0.8f, 0.8f, 0.2f}, glm::vec3(1.0f)});
  RadiosityOptions options;
  options.patch_size = 0.25f;
  const RadiositySolution stored = solve_radiosity(scene, options);
  options.max_stored_couplings = 100;  // far fewer than the couplings: the estimate gives up, and shots estimate
  const RadiositySolution fresh = solve_radiosity(scene, options);
  ASSERT_TRUE(stored.stored_couplings);
  ASSERT_FALSE(fresh.stored_couplings);
  EXPECT_EQ(stored.shots, fresh.shots);
  ASSERT_EQ(stored.irradiance.size(), fresh.irradiance.size());
  for (std::size_t p = 0; p < stored.irradiance.size(); ++p) {
    EXPECT_EQ(stored.irradiance[p], fresh.irradiance[p]) << "patch " << p;
  }
}

TEST(RayCaster, ReportsFacesLyingOnTheNearestOne) {
  // Two unit squares in the plane z = 1, facing opposite ways, and one further at z = 2.
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad_facing(scene, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}, {0.5f, 0.5f, 0.0f});
  add_quad_facing(scene, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}, {0.5f, 0.5f, 2.0f});
  add_quad_facing(scene, {0, 0, 2}, {1, 0, 2}, {1, 1, 2}, {0, 1, 2}, {0.5f, 0.5f, 0.0f});
  const RayCaster caster(scene);
  const RayCaster::Hits hits = caster.intersect_coincident({0.3f, 0.6f, 0.0f}, {0.0f, 0.0f, 1.0f}, 1e-4f);
  ASSERT_EQ(hits.count, 2);
  std::vector<std::int64_t> triangles;
  for (int k = 0; k < hits.count; ++k) {
    EXPECT_NEAR(hits.hit[static_cast<std::size_t>(k)].distance, 1.0f, 1e-5f);
    triangles.push_back(hits.hit[static_cast<std::size_t>(k)].triangle);
  }
  std::sort(triangles.begin(), triangles.end());
  EXPECT_LT(triangles[0], 2);  // one triangle of each square at z = 1, not the far one's
  EXPECT_GE(triangles[1], 2);
  EXPECT_LT(triangles[1], 4);
  const RayCaster::Hits wide = caster.intersect_coincident({0.3f, 0.6f, 0.0f}, {0.0f, 0.0f, 1.0f}, 1.5f);
  EXPECT_EQ(wide.count, 3);
  EXPECT_NEAR(wide.hit[2].distance, 2.0f, 1e-5f);
  EXPECT_EQ(caster.intersect_coincident({3.0f, 3.0f, 0.0f}, {0.0f, 0.0f, 1.0f}, 1e-4f).count, 0);
}

TEST(Radiosity, RefusesBadOptionsAndScenes) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad(scene, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0});
  RadiosityOptions options;
  EXPECT_THROW(solve_radiosity(scene, options), UsageError);  // no lights
  Scene emissive = scene;                                     // no punctual light, but an emitting surface: it solves
  emissive.materials[0].emission = glm::vec3(1.0f);
  add_quad_facing(emissive, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}, {0.5f, 0.5f, 0});
  RadiosityOptions quick;
  quick.patch_size = 0.5f;
  EXPECT_GT(solve_radiosity(emissive, quick).emitted_power, 0.0);
  scene.lights.push_back({"l", {0.5f, 0.5f, 1.0f}, glm::vec3(1.0f)});
  options.tolerance = 0.0;
  EXPECT_THROW(solve_radiosity(scene, options), UsageError);
  options.tolerance = 0.01;
  options.samples_per_side = 0;
  EXPECT_THROW(solve_radiosity(scene, options), UsageError);
  EXPECT_THROW(make_patches(scene, -1.0f), UsageError);
  EXPECT_THROW(make_patches(scene, std::nanf("")), UsageError);
  EXPECT_THROW(make_patches(scene, 1e-4f), UsageError);  // 2 x 14143^2 patches: over the limit
}

// A lamp quad mounted 0.01 under a ceiling: the ceiling's patches above it and the lamp's back face a gap thinner
// than 0.05; the ceiling beyond the lamp (its patches 0.6 of the way to their corners clear of it) and the lamp's
// underside do not.
TEST(Patches, ThoseFacingAThinGapAreFound) {
  Scene scene = with_material(glm::vec3(0.5f));
  scene.materials[0].double_sided = true;
  add_quad(scene, {-2, 1, -2}, {2, 1, -2}, {2, 1, 2}, {-2, 1, 2});  // the ceiling, y = 1
  add_quad(scene, {-0.5f, 0.99f, -0.5f}, {0.5f, 0.99f, -0.5f}, {0.5f, 0.99f, 0.5f}, {-0.5f, 0.99f, 0.5f});  // lamp
  std::vector<Patch> patches = make_patches(scene, 0.25f);
  for (Patch& p : patches) {
    p.exposed_area = p.area;
    p.exposed_centre = p.centre;
  }
  const RayCaster caster(scene);
  const std::vector<bool> in_gap = patches_facing_thin_gaps(patches, caster, 0.05f);
  std::size_t ceiling_over_lamp = 0, lamp_back = 0;
  for (std::size_t i = 0; i < patches.size(); ++i) {
    const Patch& p = patches[i];
    const bool ceiling = p.triangle < 2;
    const bool over_lamp = std::fabs(p.centre.x) < 0.5f && std::fabs(p.centre.z) < 0.5f;
    if (ceiling && p.normal.y < 0.0f && over_lamp) {
      EXPECT_TRUE(in_gap[i]) << "ceiling patch at " << p.centre.x << ", " << p.centre.z;
      ++ceiling_over_lamp;
    } else if (!ceiling && p.normal.y > 0.0f) {
      EXPECT_TRUE(in_gap[i]) << "lamp back at " << p.centre.x << ", " << p.centre.z;
      ++lamp_back;
    } else if (ceiling && p.normal.y < 0.0f && (std::fabs(p.centre.x) > 0.8f || std::fabs(p.centre.z) > 0.8f)) {
      EXPECT_FALSE(in_gap[i]) << "ceiling patch at " << p.centre.x << ", " << p.centre.z;
    } else if (!ceiling || p.normal.y > 0.0f) {
      EXPECT_FALSE(in_gap[i]) << (ceiling ? "ceiling top" : "lamp underside") << " at " << p.centre.x << ", "
                              << p.centre.z;
    }
  }
  EXPECT_GT(ceiling_over_lamp, 0u);
  EXPECT_GT(lamp_back, 0u);
  // With a gap of 0.005, thinner than the lamp's 0.01, nothing is.
  for (bool b : patches_facing_thin_gaps(patches, caster, 0.005f)) EXPECT_FALSE(b);
}

TEST(Patches, CoverTheTrianglesWithShortEdgesAndAreFoundByLocation) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad(scene, {0, 0, 0}, {3, 0, 0}, {3, 1, 0.5f}, {0, 1, 0.5f});
  const float size = 0.4f;
  const std::vector<Patch> patches = make_patches(scene, size);
  double area = 0.0;
  for (const Patch& p : patches) {
    area += p.area;
    for (int e = 0; e < 3; ++e) EXPECT_LE(glm::length(p.vertices[(e + 1) % 3] - p.vertices[e]), size * 1.0001f);
    EXPECT_NEAR(glm::dot(p.normal, glm::normalize(glm::vec3(0, -0.5f, 1))), 1.0f, 1e-5f);
  }
  EXPECT_NEAR(area, 3.0 * std::sqrt(1.25), 1e-4);
  const PatchLocator locator(patches);
  for (int t = 0; t < 2; ++t) {
    const glm::vec3 a = scene.positions[scene.indices[3 * t]];
    const glm::vec3 b = scene.positions[scene.indices[3 * t + 1]];
    const glm::vec3 c = scene.positions[scene.indices[3 * t + 2]];
    for (int s = 0; s < 400; ++s) {
      const float u = static_cast<float>((s * 37) % 100) / 100.0f + 0.003f;
      const float v = static_cast<float>((s * 61) % 100) / 100.0f * (1.0f - u);
      const glm::vec3 point = a * (1.0f - u - v) + b * u + c * v;
      const std::int64_t found = locator.find(t, u, v);
      ASSERT_GE(found, 0);
      const Patch& p = patches[static_cast<std::size_t>(found)];
      EXPECT_EQ(p.triangle, static_cast<std::uint32_t>(t));
      // The point lies in the patch: its three sub-areas add up to the patch's area.
      const float sub = 0.5f * (glm::length(glm::cross(p.vertices[1] - point, p.vertices[2] - point)) +
                                glm::length(glm::cross(p.vertices[2] - point, p.vertices[0] - point)) +
                                glm::length(glm::cross(p.vertices[0] - point, p.vertices[1] - point)));
      EXPECT_NEAR(sub, p.area, 1e-3f * p.area) << "u " << u << " v " << v;
    }
  }
}

/// The smallest and largest angle between `axis` and the directions from `origin` to a patch's corners and
/// centre (for a patch small against its distance, the range of angles it spans).
std::pair<float, float> angle_range(const Patch& p, const glm::vec3& origin, const glm::vec3& axis) {
  float lo = 10.0f, hi = -1.0f;
  for (const glm::vec3& x : {p.vertices[0], p.vertices[1], p.vertices[2], p.centre}) {
    const float a = std::acos(std::clamp(glm::dot(glm::normalize(x - origin), axis), -1.0f, 1.0f));
    lo = std::min(lo, a);
    hi = std::max(hi, a);
  }
  return {lo, hi};
}

// A spot light 2 above a plate, pointing straight down, inner cone 20 degrees, outer 35. Patches wholly inside
// the inner cone get I cos / r^2 (the point-light law, exact up to the patch mean against its centre: measured
// under 0.1 %, asserted 0.5 %), wholly outside the outer cone exactly 0, in between the falloff t^2 at the
// centre (sampled per sub-triangle: measured at most 0.4 % of I cos / r^2, asserted 2 %). The plate catches the
// whole cone, so its power is light_power()'s (measured 0.02 % off, asserted 0.5 %).
TEST(DirectLight, SpotConeEdgesOnAPlate) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad_facing(scene, {-3, -3, 0}, {3, -3, 0}, {3, 3, 0}, {-3, 3, 0}, {0, 0, 1});
  Light spot;
  spot.type = LightType::Spot;
  spot.position = {0.1f, -0.05f, 2.0f};
  spot.direction = {0, 0, -1};
  spot.color = {3.0f, 2.0f, 1.0f};
  spot.inner_cone = 20.0f * static_cast<float>(kPi) / 180.0f;
  spot.outer_cone = 35.0f * static_cast<float>(kPi) / 180.0f;
  const std::vector<Patch> patches = make_patches(scene, 0.1f);
  const float cos_inner = std::cos(spot.inner_cone), cos_outer = std::cos(spot.outer_cone);
  int inside = 0, outside = 0, between = 0;
  double power = 0.0, worst_inside = 0.0, worst_between = 0.0;
  for (const Patch& p : patches) {
    const glm::vec3 e = direct_irradiance(p, spot, 2, nullptr);
    power += p.area * (e.x + e.y + e.z);
    const auto [lo, hi] = angle_range(p, spot.position, spot.direction);
    const glm::vec3 d = spot.position - p.centre;
    const float r = glm::length(d);
    const float law = d.z / (r * r * r);  // cos / r^2 at the centre
    if (hi < spot.inner_cone) {
      ++inside;
      worst_inside = std::max(worst_inside, std::fabs(e.x / (spot.color.x * law) - 1.0));
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(e[c], spot.color[c] * law, 0.005f * spot.color[c] * law);
    } else if (lo > spot.outer_cone) {
      ++outside;
      EXPECT_EQ(e, glm::vec3(0.0f));
    } else if (lo > spot.inner_cone && hi < spot.outer_cone) {
      ++between;
      const float t = (d.z / r - cos_outer) / (cos_inner - cos_outer);
      worst_between = std::max(worst_between,
                               static_cast<double>(std::fabs(e.x - spot.color.x * law * t * t) / (spot.color.x * law)));
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(e[c], spot.color[c] * law * t * t, 0.02f * spot.color[c] * law);
    }
  }
  const double expected = light_power(spot, scene.bounds());
  std::cout << "spot: worst inside " << worst_inside << ", worst between " << worst_between << " of I cos / r^2; "
            << "power on the plate " << power / expected << " of the cone's\n";
  EXPECT_GT(inside, 100);
  EXPECT_GT(outside, 100);
  EXPECT_GT(between, 100);
  // The cone's flux: 2 pi I (1 - cos inner + (cos inner - cos outer) / 3).
  EXPECT_NEAR(expected, 2.0 * kPi * 6.0 * (1.0 - cos_inner + (cos_inner - cos_outer) / 3.0), 1e-5 * expected);
  EXPECT_NEAR(power, expected, 0.005 * expected);
}

// A directional light shining down at atan(1/2) from the vertical onto a plate, a slab 1 to 1.2 above it:
// the shadow spans x in [0, 1.1] (|z| < 0.5) as geometry says. Patches wholly inside it get exactly 0, those
// wholly outside E cos exactly (float rounding), those the edge crosses something in between.
TEST(DirectLight, DirectionalShadowOfASlabOnAPlate) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad_facing(scene, {-2, 0, -2}, {2, 0, -2}, {2, 0, 2}, {-2, 0, 2}, {0, 1, 0});
  add_box(scene, {-0.5f, 1.0f, -0.5f}, {0.5f, 1.2f, 0.5f}, false);
  Light sun;
  sun.type = LightType::Directional;
  sun.direction = glm::normalize(glm::vec3(1, -2, 0));
  sun.color = {2.0f, 1.0f, 0.5f};
  const RayCaster caster(scene);
  const std::vector<Patch> patches = make_patches(scene, 0.1f);
  const float cosine = 2.0f / std::sqrt(5.0f);
  int shadowed = 0, lit = 0, edge = 0;
  for (const Patch& p : patches) {
    if (p.triangle >= 2) continue;  // the plate only
    const glm::vec3 e = direct_irradiance(p, sun, 2, &caster);
    float x_lo = 10.0f, x_hi = -10.0f, z_lo = 10.0f, z_hi = -10.0f;
    for (const glm::vec3& v : p.vertices) {
      x_lo = std::min(x_lo, v.x), x_hi = std::max(x_hi, v.x), z_lo = std::min(z_lo, v.z), z_hi = std::max(z_hi, v.z);
    }
    if (x_lo > 0.0f && x_hi < 1.1f && z_lo > -0.5f && z_hi < 0.5f) {
      ++shadowed;
      EXPECT_EQ(e, glm::vec3(0.0f)) << p.centre.x << ", " << p.centre.z;
    } else if (x_hi < 0.0f || x_lo > 1.1f || z_hi < -0.5f || z_lo > 0.5f) {
      ++lit;
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(e[c], sun.color[c] * cosine, 1e-5f * sun.color[c]);
    } else {
      ++edge;
      EXPECT_LE(e.x, sun.color.x * cosine * (1.0f + 1e-5f));
    }
  }
  EXPECT_GT(shadowed, 100);
  EXPECT_GT(lit, 1000);
  EXPECT_GT(edge, 20);
  // The slab's top faces the light; its side facing away gets nothing.
  for (const Patch& p : patches) {
    if (p.triangle < 2) continue;
    const glm::vec3 e = direct_irradiance(p, sun, 2, &caster);
    if (p.normal.y > 0.999f) {
      EXPECT_NEAR(e.x, sun.color.x * cosine, 1e-5f);
    }
    if (p.normal.x > 0.999f) {
      EXPECT_EQ(e, glm::vec3(0.0f));
    }
  }
  // Its flux into the scene's box: E times the box's area across the direction.
  const glm::vec3 extent = scene.bounds().extent();
  const double across = extent.x * extent.z * (2.0 / std::sqrt(5.0)) + extent.y * extent.z * (1.0 / std::sqrt(5.0));
  EXPECT_NEAR(light_power(sun, scene.bounds()), 3.5 * across, 1e-5 * 3.5 * across);
}

/// Form factor from a differential area facing a parallel rectangle [0, a] x [0, b] at distance c, the area
/// under the corner (Howell B-3).
double corner_form_factor(double a, double b, double c) {
  const double x = a / c, y = b / c;
  const double sx = std::sqrt(1.0 + x * x), sy = std::sqrt(1.0 + y * y);
  return (x / sx * std::atan(y / sx) + y / sy * std::atan(x / sy)) / (2.0 * kPi);
}

// An emissive 1 x 1 panel facing a parallel plate 1 below it: the plate's direct irradiance is the panel's
// first shot, pi L F(dA -> panel), F from Howell's differential-area-to-rectangle factor (four corner
// rectangles around the point). Measured at the patch nearest the centre: 0.1 % off; asserted 2 %. Emitted
// power is pi L A; the panel does not irradiate itself.
TEST(Emission, PanelOverAParallelPlateGivesTheAnalyticFormFactor) {
  Scene scene = with_material(glm::vec3(0.5f));
  const glm::vec3 radiance(1.0f, 0.5f, 0.25f);
  scene.materials.push_back({"panel", glm::vec3(0.0f), radiance});
  add_quad_facing(scene, {-1.5f, -1.5f, 0}, {1.5f, -1.5f, 0}, {1.5f, 1.5f, 0}, {-1.5f, 1.5f, 0}, {0, 0, 1});
  add_quad_facing(scene, {-0.5f, -0.5f, 1}, {0.5f, -0.5f, 1}, {0.5f, 0.5f, 1}, {-0.5f, 0.5f, 1}, {0, 0, 0}, 1);
  RadiosityOptions options;
  options.patch_size = 0.2f;
  options.max_shots = 0;
  const RadiositySolution s = solve_radiosity(scene, options);
  EXPECT_EQ(s.shots, 0);
  EXPECT_GT(s.emitter_shots, 0);
  const double sum = radiance.x + radiance.y + radiance.z;
  EXPECT_NEAR(s.emitted_power, kPi * sum, 1e-5 * kPi * sum);
  std::size_t centre = 0;
  double nearest = 1e30, landed = 0.0;
  for (std::size_t p = 0; p < s.patches.size(); ++p) {
    const Patch& patch = s.patches[p];
    if (patch.triangle >= 2) {
      EXPECT_EQ(s.direct[p], glm::vec3(0.0f));  // coplanar with itself, facing away from the plate
      continue;
    }
    landed += patch.area * (s.direct[p].x + s.direct[p].y + s.direct[p].z);
    EXPECT_EQ(s.irradiance[p], s.direct[p]);  // no shots: direct light only
    const double d = glm::length(patch.centre);
    if (d < nearest) nearest = d, centre = p;
  }
  const glm::dvec3 x(s.patches[centre].centre);
  const double f = corner_form_factor(0.5 - x.x, 0.5 - x.y, 1.0) + corner_form_factor(0.5 + x.x, 0.5 - x.y, 1.0) +
                   corner_form_factor(0.5 - x.x, 0.5 + x.y, 1.0) + corner_form_factor(0.5 + x.x, 0.5 + x.y, 1.0);
  std::cout << "panel over plate: " << s.direct[centre].x << " at the centre patch, analytic " << kPi * f
            << "; the plate catches " << landed / s.emitted_power << " of the emitted power\n";
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(s.direct[centre][c], kPi * radiance[c] * f, 0.02 * kPi * radiance[c] * f);
  // The plate (3 x 3, 1 below a 1 x 1 panel) catches most of it: Howell C-11 for parallel squares of different
  // sizes gives 0.6 to 0.7; only what leaves past its edges is lost.
  EXPECT_GT(landed / s.emitted_power, 0.5);
  EXPECT_LT(landed / s.emitted_power, 1.0);
}

// A closed box of uniform albedo rho, a point light inside: each bounce returns rho of the last (every form
// factor row sums to 1 inside a closed convex box), so the area-weighted mean irradiance is the direct mean over
// 1 - rho. Measured with tolerance 1e-3: 0.1 % off; asserted 0.5 %.
TEST(Radiosity, ClosedBoxMeanIrradianceIsTheGeometricSeries) {
  const float rho = 0.6f;
  Scene scene = with_material(glm::vec3(rho));
  add_closed_box(scene, glm::vec3(0.0f), glm::vec3(1.0f, 0.8f, 1.2f));
  scene.lights.push_back({"light", {0.7f, 0.3f, 0.4f}, glm::vec3(1.0f, 2.0f, 0.5f)});
  RadiosityOptions options;
  options.patch_size = 0.35f;
  options.tolerance = 1e-3;
  const RadiositySolution s = solve_radiosity(scene, options);
  ASSERT_TRUE(s.converged);
  glm::dvec3 total(0.0), direct(0.0);
  double area = 0.0;
  for (std::size_t p = 0; p < s.patches.size(); ++p) {
    const double a = s.patches[p].exposed_area;
    area += a;
    total += glm::dvec3(s.irradiance[p]) * a;
    direct += glm::dvec3(s.direct[p]) * a;
  }
  for (int c = 0; c < 3; ++c) {
    const double expected = direct[c] / area / (1.0 - rho);
    std::cout << "closed box channel " << c << ": mean " << total[c] / area << ", direct / (1 - rho) " << expected
              << "\n";
    EXPECT_NEAR(total[c] / area, expected, 0.005 * expected);
  }
}

// A plate lit from below: one-sided (facing up) it gets nothing; double-sided its back patches get the
// point-light law and its front ones nothing. The layout: each triangle's n x n front patches, then its n x n
// back ones, found by PatchLocator.
TEST(DoubleSided, PlateLitFromBelowGetsLightOnlyWhenDoubleSided) {
  for (const bool two : {false, true}) {
    Scene scene = with_material(glm::vec3(0.5f));
    scene.materials[0].double_sided = two;
    add_quad_facing(scene, {-0.5f, -0.5f, 0}, {0.5f, -0.5f, 0}, {0.5f, 0.5f, 0}, {-0.5f, 0.5f, 0}, {0, 0, 1});
    const std::vector<Patch> patches = make_patches(scene, 0.4f);  // 4 x 4 per triangle
    const std::size_t per_side = 2 * 4 * 4;
    ASSERT_EQ(patches.size(), two ? 2 * per_side : per_side);
    const glm::vec3 light(0.1f, 0.2f, -2.0f), intensity(1.0f, 2.0f, 3.0f);
    int lit = 0;
    for (const Patch& p : patches) {
      const glm::vec3 e = direct_irradiance(p, light, intensity, 2, nullptr);
      if (!p.back) {
        EXPECT_EQ(e, glm::vec3(0.0f));
        EXPECT_NEAR(p.normal.z, 1.0f, 1e-6f);
        continue;
      }
      EXPECT_NEAR(p.normal.z, -1.0f, 1e-6f);
      const glm::vec3 d = light - p.centre;
      const float law = -d.z / std::pow(glm::length(d), 3.0f);
      EXPECT_NEAR(e.y, 2.0f * law, 0.005f * 2.0f * law);  // the patch mean against its centre: measured 0.26 %
      ++lit;
    }
    EXPECT_EQ(lit, two ? static_cast<int>(per_side) : 0);
    const PatchLocator locator(patches);
    for (std::int64_t t = 0; t < 2; ++t) {
      const std::int64_t front = locator.find(t, 0.3f, 0.2f), back = locator.find(t, 0.3f, 0.2f, true);
      ASSERT_GE(front, 0);
      EXPECT_FALSE(patches[static_cast<std::size_t>(front)].back);
      if (!two) {
        EXPECT_EQ(back, -1);
        continue;
      }
      ASSERT_GE(back, 0);
      const Patch& b = patches[static_cast<std::size_t>(back)];
      EXPECT_TRUE(b.back);
      EXPECT_EQ(b.triangle, static_cast<std::uint32_t>(t));
      EXPECT_EQ(back, front + 16);  // n x n after its front
      EXPECT_NEAR(glm::length(b.centre - patches[static_cast<std::size_t>(front)].centre), 0.0f, 1e-6f);
    }
  }
}

// The buried-sample test sees the back of a one-sided plate lying just above a floor, so the floor under it is
// inside closed geometry; a double-sided plate has no back, and the floor under it stays a surface.
TEST(DoubleSided, NothingIsBuriedUnderADoubleSidedPlate) {
  for (const bool two : {false, true}) {
    Scene scene = with_material(glm::vec3(0.5f));
    scene.materials.push_back({"plate", glm::vec3(0.5f), glm::vec3(0.0f), two});
    add_quad_facing(scene, {-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}, {0, 0, 1});
    add_quad_facing(scene, {-0.8f, -0.8f, 0.05f}, {0.8f, -0.8f, 0.05f}, {0.8f, 0.8f, 0.05f}, {-0.8f, 0.8f, 0.05f},
                    {0, 0, 1}, 1);
    scene.lights.push_back({"above", {0.0f, 0.0f, 2.0f}, glm::vec3(1.0f)});
    RadiosityOptions options;
    options.patch_size = 0.25f;
    options.max_shots = 0;
    const RadiositySolution s = solve_radiosity(scene, options);
    int under = 0;
    for (const Patch& p : s.patches) {
      if (p.triangle >= 2) {
        EXPECT_EQ(p.exposed_area, p.area);  // the plate itself, both sides
        continue;
      }
      bool inside = true;
      for (const glm::vec3& v : p.vertices) inside = inside && std::fabs(v.x) < 0.7f && std::fabs(v.y) < 0.7f;
      if (!inside) continue;
      ++under;
      if (two) {
        EXPECT_EQ(p.exposed_area, p.area);
      } else {
        EXPECT_EQ(p.exposed_area, 0.0f);
      }
    }
    EXPECT_GT(under, 4);
  }
}

// The built-in Cornell box: its only light is the emissive quad in the ceiling. Emitted power is pi L times the
// quad's 130 x 105 mm. Closed by a front wall, the quad's first shot lands wholly on the walls, and the power
// balances (absorbed plus unshot is the emitted power): measured direct 99.85 %, balance 99.6 %, asserted 0.5 %
// and 2 %. Open, the rest leaves through the front: measured direct 81 %, absorbed plus unshot 69 %.
TEST(Radiosity, CornellBoxLitByItsEmissiveQuadBalances) {
  for (const bool closed : {true, false}) {
    Scene scene = builtin_scene("cornell");
    ASSERT_TRUE(scene.lights.empty());
    if (closed) {
      add_quad_facing(scene, {0, 0, 0}, {556, 0, 0}, {556, 548.8f, 0}, {0, 548.8f, 0}, {278, 274, 300}, 0);
    }
    RadiosityOptions options;
    options.patch_size = 100.0f;
    options.tolerance = 0.05;  // the balance counts what is unshot; a tighter tolerance only takes longer
    const RadiositySolution s = solve_radiosity(scene, options);
    ASSERT_TRUE(s.converged);
    const glm::vec3 radiance(18.387f, 10.9873f, 2.75357f);
    const double emitted = kPi * (radiance.x + radiance.y + radiance.z) * 130.0 * 105.0;
    EXPECT_NEAR(s.emitted_power, emitted, 1e-4 * emitted);
    double absorbed = 0.0, direct = 0.0;
    for (std::size_t p = 0; p < s.patches.size(); ++p) {
      const Patch& patch = s.patches[p];
      for (int c = 0; c < 3; ++c) {
        absorbed += patch.exposed_area * (1.0 - patch.albedo[c]) * s.irradiance[p][c];
        direct += patch.exposed_area * s.direct[p][c];
        EXPECT_LE(s.direct[p][c], s.irradiance[p][c] * (1.0f + 1e-6f));
      }
    }
    std::cout << "Cornell box (" << (closed ? "closed" : "open") << "): " << s.emitter_shots << " emitter shots, "
              << s.shots << " shots; direct " << direct / emitted << ", absorbed + unshot "
              << (absorbed + s.unshot_power) / emitted << " of the emitted\n";
    if (closed) {
      EXPECT_NEAR(direct / emitted, 1.0, 0.005);
      EXPECT_NEAR((absorbed + s.unshot_power) / emitted, 1.0, 0.02);
    } else {
      EXPECT_LT(direct / emitted, 1.0);
      EXPECT_GT((absorbed + s.unshot_power) / emitted, 0.5);
    }
  }
}

TEST(CompareMetrics, IdenticalInputsScoreZeroErrorAndFullCorrelation) {
  const std::vector<float> areas = {1.0f, 2.0f, 0.5f, 1.5f};
  const std::vector<glm::vec3> r = {{1, 2, 3}, {0.5f, 0.5f, 0.5f}, {0.1f, 0, 0.2f}, {4, 1, 0}};
  const std::vector<bool> unlit = {false, true, true, false};
  const ComparisonMetrics m = compare_irradiance(areas, r, r, unlit);
  EXPECT_NEAR(m.scale, 1.0, 1e-12);
  EXPECT_NEAR(m.relative_rmse, 0.0, 1e-12);
  EXPECT_NEAR(m.relative_rmse_unlit, 0.0, 1e-12);
  EXPECT_NEAR(m.leak_ratio, 1.0, 1e-12);
  EXPECT_NEAR(m.correlation, 1.0, 1e-12);
  EXPECT_EQ(m.unlit_patches, 2u);
}

TEST(CompareMetrics, ScalingEveryLightLeavesTheFittedErrorsUnchanged) {
  const std::vector<float> areas = {1.0f, 2.0f, 0.5f, 1.5f};
  const std::vector<glm::vec3> r = {{1, 2, 3}, {0.5f, 0.5f, 0.5f}, {0.1f, 0, 0.2f}, {4, 1, 0}};
  const std::vector<glm::vec3> v = {{2, 2, 2}, {1, 0.2f, 0.5f}, {0.4f, 0.3f, 0}, {3, 3, 1}};
  const std::vector<bool> unlit = {false, true, true, false};
  const ComparisonMetrics base = compare_irradiance(areas, r, v, unlit);
  std::vector<glm::vec3> v_scaled = v, r_scaled = r;
  for (glm::vec3& x : v_scaled) x *= 7.0f;
  for (glm::vec3& x : r_scaled) x *= 0.25f;
  const ComparisonMetrics scaled = compare_irradiance(areas, r, v_scaled, unlit);
  const ComparisonMetrics both = compare_irradiance(areas, r_scaled, v_scaled, unlit);
  for (const ComparisonMetrics& m : {scaled, both}) {
    EXPECT_NEAR(m.relative_rmse, base.relative_rmse, 1e-6);
    EXPECT_NEAR(m.relative_rmse_unlit, base.relative_rmse_unlit, 1e-6);
    EXPECT_NEAR(m.leak_ratio, base.leak_ratio, 1e-6);
    EXPECT_NEAR(m.correlation, base.correlation, 1e-6);
  }
  EXPECT_NEAR(scaled.scale, base.scale / 7.0, 1e-7);
  EXPECT_GT(base.relative_rmse, 0.1);
}

TEST(CompareMetrics, HandMadePairHasItsKnownError) {
  // R = 1 on two unit patches, V = 1 and 3 (every channel). s = (1 + 3) / (1 + 9) = 0.4; s V = 0.4, 1.2;
  // squared errors 0.36 + 0.04 = 0.4 over |R|^2 = 2: relative RMSE sqrt(0.2). Patch 2 unlit: its error is
  // 0.2 / 1, and the leak ratio 1.2.
  const std::vector<float> areas = {1.0f, 1.0f};
  const std::vector<glm::vec3> r = {glm::vec3(1.0f), glm::vec3(1.0f)};
  const std::vector<glm::vec3> v = {glm::vec3(1.0f), glm::vec3(3.0f)};
  const ComparisonMetrics m = compare_irradiance(areas, r, v, {false, true});
  EXPECT_NEAR(m.scale, 0.4, 1e-9);
  EXPECT_NEAR(m.relative_rmse, std::sqrt(0.2), 1e-7);
  EXPECT_NEAR(m.relative_rmse_unlit, 0.2, 1e-7);
  EXPECT_NEAR(m.leak_ratio, 1.2, 1e-7);
  EXPECT_TRUE(std::isnan(m.correlation));  // a constant reference has no variance
  EXPECT_THROW(compare_irradiance(areas, r, {glm::vec3(1.0f)}, {false, true}), UsageError);
}

// Block figures of a picture against a noisy reference. An 8 x 8 image in 4 x 4 blocks whose reference is 1, 2, 3
// and 4 (every channel) and whose candidate is 1.1 times it: mean ratio 1.1, correlation 1, relative RMSE
// 0.1 * rms / mean = 0.1 * sqrt(30 / 4) / 2.5. A pixel variance of 0.16 is 0.01 in a block of 16: the reference's
// noise is 0.1 / 2.5, and taken out of the mean squared error 0.075 it leaves sqrt(0.065) / 2.5.
TEST(ImageMetrics, BlocksOfAKnownErrorWithTheReferenceNoiseTakenOut) {
  const int w = 8, h = 8;
  std::vector<glm::vec3> reference(64), candidate(64), variance(64, glm::vec3(0.16f));
  PictureRegions regions;
  regions.names = {"left", "right"};
  regions.of_pixel.assign(64, 0);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const auto i = static_cast<std::size_t>(y * w + x);
      reference[i] = glm::vec3(static_cast<float>(1 + (x / 4) + 2 * (y / 4)));
      candidate[i] = 1.1f * reference[i];
      regions.of_pixel[i] = x < 4 ? 0 : 1;
    }
  }
  const ImageComparison c = compare_images(reference, variance, candidate, regions, w, h, 4);
  EXPECT_EQ(c.whole.blocks, 4u);
  EXPECT_NEAR(c.whole.mean_ratio, 1.1, 1e-6);
  EXPECT_NEAR(c.whole.correlation, 1.0, 1e-9);
  EXPECT_NEAR(c.whole.relative_rmse, 0.1 * std::sqrt(30.0 / 4.0) / 2.5, 1e-6);
  EXPECT_NEAR(c.whole.reference_noise, 0.1 / 2.5, 1e-6);
  EXPECT_NEAR(c.whole.relative_rmse_denoised, std::sqrt(0.065) / 2.5, 1e-6);
  ASSERT_EQ(c.regions.size(), 2u);
  EXPECT_EQ(c.regions[0].blocks, 2u);  // the left blocks, 1 and 3
  EXPECT_NEAR(c.regions[0].mean_ratio, 1.1, 1e-6);
  EXPECT_NEAR(c.regions[0].relative_rmse, 0.1 * std::sqrt(10.0 / 2.0) / 2.0, 1e-6);

  // A block counts where half its pixels are in what is measured: the top-left block with 8 pixels of the right
  // face counts for both faces, with 7 for the left one only.
  for (int moved : {8, 7}) {
    PictureRegions mixed = regions;
    for (int k = 0; k < moved; ++k) mixed.of_pixel[static_cast<std::size_t>((k / 4) * w + (k % 4))] = 1;
    const ImageComparison m = compare_images(reference, variance, candidate, mixed, w, h, 4);
    EXPECT_EQ(m.regions[1].blocks, moved == 8 ? 3u : 2u) << moved;
    EXPECT_EQ(m.regions[0].blocks, 2u) << moved;
  }
  // Pixels in no face count for nothing: a block with 9 of them left out does not count.
  PictureRegions sparse = regions;
  for (int k = 0; k < 9; ++k) sparse.of_pixel[static_cast<std::size_t>((k / 4) * w + (k % 4))] = -1;
  EXPECT_EQ(compare_images(reference, variance, candidate, sparse, w, h, 4).whole.blocks, 3u);

  EXPECT_THROW(compare_images(reference, variance, candidate, regions, w, h, 0), UsageError);
  EXPECT_THROW(compare_images(reference, variance, candidate, regions, w, h - 1, 4), UsageError);
  regions.of_pixel[5] = 2;  // no such face
  EXPECT_THROW(compare_images(reference, variance, candidate, regions, w, h, 4), UsageError);
}

// The Cornell box's faces as its camera sees them: one per node, material and plane, the lamp and the outlines in
// none.
TEST(ImageMetrics, TheCornellBoxFacesAreItsPlanes) {
  const Scene scene = builtin_scene("cornell");
  const std::vector<Patch> patches = make_patches(scene, 60.0f);
  const RayCaster caster(scene);
  const int size = 96;
  const PrimaryHits hits = cast_primary_rays(
      caster, patches, PictureCamera{{278.0f, 273.0f, -800.0f}, {278.0f, 273.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, 39.3077f},
      size, size);
  const PictureRegions regions = picture_regions(scene, patches, hits);
  const auto face_at = [&](int x, int y) {
    const int r = regions.of_pixel[static_cast<std::size_t>(y * size + x)];
    return r >= 0 ? regions.names[static_cast<std::size_t>(r)] : std::string("none");
  };
  EXPECT_EQ(face_at(48, 30), "room, white, facing -z at z=559.200");  // the back wall above the blocks
  EXPECT_EQ(face_at(20, 90), "room, white, facing +y at y=0.000");    // the floor, left of the blocks
  EXPECT_EQ(face_at(48, 4), "room, white, facing -y at y=548.800");   // the ceiling in front of the lamp
  EXPECT_NE(face_at(6, 48).find("room, red, facing -x"), std::string::npos) << face_at(6, 48);
  // The lamp (emissive) and the pixels around it are in no face.
  std::size_t lamp = 0;
  for (std::size_t i = 0; i < hits.patch.size(); ++i) {
    if (hits.patch[i] < 0 || patches[static_cast<std::size_t>(hits.patch[i])].emitted.x <= 0.0f) continue;
    ++lamp;
    EXPECT_EQ(regions.of_pixel[i], -1);
  }
  EXPECT_GT(lamp, 10u);
  // No pixel in a face is next to one that sees nothing or the lamp, or on the picture's border.
  std::size_t outlined = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      if (regions.of_pixel[static_cast<std::size_t>(y * size + x)] < 0) continue;
      bool beside_nothing = x == 0 || y == 0 || x + 1 == size || y + 1 == size;
      for (int d = 0; d < 9 && !beside_nothing; ++d) {
        const std::int64_t p = hits.patch[static_cast<std::size_t>((y + d / 3 - 1) * size + x + d % 3 - 1)];
        beside_nothing = p < 0 || patches[static_cast<std::size_t>(p)].emitted.x > 0.0f;
      }
      if (beside_nothing) ++outlined;
    }
  }
  EXPECT_EQ(outlined, 0u);
  EXPECT_GE(regions.names.size(), 10u);  // 6 of the room (its red wall is two planes), at least 2 of each block
  EXPECT_LE(regions.names.size(), 17u);
}

// The path-traced reference against analytic answers. A closed box whose walls all emit Le and reflect rho: every
// point sees L = Le / (1 - rho), of it Le + rho Le direct (the emission seen, and reflected once) and the rest
// indirect; at a pixel in the middle of the view the camera sees the same everywhere.
TEST(PathTrace, ClosedGlowingBoxIsTheGeometricSeriesOfItsAlbedo) {
  const float rho = 0.5f;
  Scene scene = with_material(glm::vec3(rho));
  scene.materials[0].emission = glm::vec3(1.0f);
  add_closed_box(scene, glm::vec3(0.0f), glm::vec3(1.0f, 0.8f, 1.2f));
  const glm::mat4 view_projection =
      glm::perspective(glm::radians(60.0f), 4.0f / 3.0f, 0.01f, 10.0f) *
      glm::lookAt(glm::vec3(0.5f, 0.4f, 0.6f), glm::vec3(0.5f, 0.4f, 1.2f), glm::vec3(0.0f, 1.0f, 0.0f));
  PathTraceOptions options;
  options.width = 32;
  options.height = 24;
  options.samples = 64;
  const PathTraceImage image = path_trace(scene, view_projection, options);
  ASSERT_EQ(image.direct.size(), 32u * 24u);
  glm::dvec3 direct(0.0), indirect(0.0);
  for (std::size_t p = 0; p < image.direct.size(); ++p) {
    direct += glm::dvec3(image.direct[p]);
    indirect += glm::dvec3(image.indirect[p]);
  }
  direct /= static_cast<double>(image.direct.size());
  indirect /= static_cast<double>(image.direct.size());
  EXPECT_GT(image.relative_error, 0.0);
  EXPECT_LT(image.relative_error, 0.01);
  const double tolerance = 4.0 * image.relative_error * 2.0 + 1e-3;
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(direct[c], 1.0 + rho, tolerance) << "channel " << c;
    EXPECT_NEAR(direct[c] + indirect[c], 1.0 / (1.0 - rho), tolerance) << "channel " << c;
  }
  // Deterministic for a seed, and another seed is another estimate of the same.
  EXPECT_EQ(path_trace(scene, view_projection, options).indirect, image.indirect);
  options.seed = 7;
  EXPECT_NE(path_trace(scene, view_projection, options).indirect, image.indirect);
}

// A point light of intensity I a height h above a white plate, seen from above: the plate's radiance under it is
// rho I h / (pi r^3) (one shadow ray per light: the only noise is where in its pixel a path starts, which 64 paths
// average to within 2e-3 of the value at the pixel's centre), and nothing reflects a second time.
TEST(PathTrace, PointLightOverAPlateIsItsInverseSquare) {
  const float rho = 0.8f;
  Scene scene = with_material(glm::vec3(rho));
  add_quad(scene, {-5.0f, 0.0f, -5.0f}, {-5.0f, 0.0f, 5.0f}, {5.0f, 0.0f, 5.0f}, {5.0f, 0.0f, -5.0f});
  const float intensity = 3.0f, height = 2.0f;
  scene.lights.push_back({"light", {0.0f, height, 0.0f}, glm::vec3(intensity)});
  const glm::mat4 view_projection =
      glm::perspective(glm::radians(2.0f), 1.0f, 0.1f, 100.0f) *
      glm::lookAt(glm::vec3(0.0f, 10.0f, 0.0f), glm::vec3(0.0f), glm::vec3(0.0f, 0.0f, -1.0f));
  PathTraceOptions options;
  options.width = 5;
  options.height = 5;
  options.samples = 64;
  const PathTraceImage image = path_trace(scene, view_projection, options);
  const glm::mat4 inverse = glm::inverse(view_projection);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 5; ++x) {
      // Where the pixel's centre sees the plate: E = I h / r^3 there.
      const float ndc_x = (static_cast<float>(x) + 0.5f) / 2.5f - 1.0f;
      const float ndc_y = 1.0f - (static_cast<float>(y) + 0.5f) / 2.5f;
      const glm::vec4 near = inverse * glm::vec4(ndc_x, ndc_y, -1.0f, 1.0f);
      const glm::vec4 far = inverse * glm::vec4(ndc_x, ndc_y, 1.0f, 1.0f);
      const glm::vec3 a = glm::vec3(near) / near.w, b = glm::vec3(far) / far.w;
      const glm::vec3 on_plate = a + (a.y / (a.y - b.y)) * (b - a);
      const double r = glm::length(on_plate - scene.lights[0].position);
      const double expected = rho * intensity * height / (kPi * r * r * r);
      const std::size_t p = static_cast<std::size_t>(5 * y + x);
      EXPECT_NEAR(image.direct[p].x, expected, 2e-3 * expected) << "pixel " << x << ", " << y;
      EXPECT_EQ(image.indirect[p], glm::vec3(0.0f));
    }
  }
  // The plate's back is one-sided: seen from below it neither reflects nor emits.
  const glm::mat4 from_below = glm::perspective(glm::radians(2.0f), 1.0f, 0.1f, 100.0f) *
                               glm::lookAt(glm::vec3(0.0f, -10.0f, 0.0f), glm::vec3(0.0f), glm::vec3(0.0f, 0.0f, 1.0f));
  const PathTraceImage below = path_trace(scene, from_below, options);
  for (const glm::vec3& v : below.direct) EXPECT_EQ(v, glm::vec3(0.0f));
  options.samples = 0;
  EXPECT_THROW(path_trace(scene, view_projection, options), UsageError);
}

// The other punctual lights over the same plate, each against incident_light's definition at points of the plate
// seen by a one-pixel camera of a hundredth of a degree: a sun at 60 degrees (E cos), a spot inside its inner cone,
// in its falloff and outside it, a point light with a range inside and beyond it; and a second plate above the first,
// which the sun cannot reach under it (its shadow).
TEST(PathTrace, EveryPunctualLightFollowsTheDefinitionOfIncidentLight) {
  const float rho = 0.6f;
  Light sun{"sun", glm::vec3(0.0f), glm::vec3(2.0f), LightType::Directional,
            glm::normalize(glm::vec3(0.0f, -std::sin(glm::radians(60.0f)), -std::cos(glm::radians(60.0f))))};
  Light spot{"spot", {0.5f, 3.0f, 0.0f}, glm::vec3(20.0f), LightType::Spot, {0.0f, -1.0f, 0.0f}};
  spot.inner_cone = 0.3f;
  spot.outer_cone = 0.6f;
  Light ranged{"ranged", {-1.0f, 1.5f, 0.5f}, glm::vec3(5.0f)};
  ranged.range = 3.0f;
  const std::vector<std::pair<Light, std::vector<glm::vec3>>> cases = {
      {sun, {{0.0f, 0.0f, 0.0f}, {3.0f, 0.0f, -2.0f}}},
      {spot, {{0.5f, 0.0f, 0.0f}, {1.9f, 0.0f, 0.0f}, {0.5f, 0.0f, 1.6f}, {3.5f, 0.0f, 0.0f}}},
      {ranged, {{-1.0f, 0.0f, 0.5f}, {1.5f, 0.0f, 0.5f}, {2.5f, 0.0f, 0.5f}}}};
  std::size_t lit = 0, dark = 0;
  for (const auto& [light, points] : cases) {
    SCOPED_TRACE(light.name);
    Scene scene = with_material(glm::vec3(rho));
    add_quad(scene, {-20.0f, 0.0f, -20.0f}, {-20.0f, 0.0f, 20.0f}, {20.0f, 0.0f, 20.0f}, {20.0f, 0.0f, -20.0f});
    scene.lights.push_back(light);
    PathTraceOptions options;
    options.width = 1;
    options.height = 1;
    options.samples = 1;
    for (const glm::vec3& q : points) {
      const glm::mat4 view_projection = glm::perspective(glm::radians(0.01f), 1.0f, 0.1f, 100.0f) *
                                        glm::lookAt(q + glm::vec3(0.0f, 5.0f, 0.0f), q, glm::vec3(0.0f, 0.0f, -1.0f));
      const IncidentLight in = incident_light(light, q);
      const double expected = rho / kPi * in.irradiance.x * std::max(0.0f, in.to_light.y);
      const float got = path_trace(scene, view_projection, options).direct.at(0).x;
      // The pixel is 1e-3 units wide there: the spot's falloff and the range's window change by a little within it.
      EXPECT_NEAR(got, expected, 5e-3 * expected + 1e-7) << q.x << ", " << q.z;
      (expected > 0.0 ? lit : dark) += 1;
    }
  }
  EXPECT_EQ(lit, 7u) << "the points in the light";
  EXPECT_EQ(dark, 2u) << "outside the spot's cone and beyond the range";
  // A plate a unit above the floor shadows an overhead sun: seen from the side, low, the floor under it is dark and
  // beside it lit.
  Scene scene = with_material(glm::vec3(rho));
  add_quad(scene, {-20.0f, 0.0f, -20.0f}, {-20.0f, 0.0f, 20.0f}, {20.0f, 0.0f, 20.0f}, {20.0f, 0.0f, -20.0f});
  add_quad(scene, {-0.5f, 1.0f, -0.5f}, {-0.5f, 1.0f, 0.5f}, {0.5f, 1.0f, 0.5f}, {0.5f, 1.0f, -0.5f});
  scene.lights.push_back(Light{"sun", glm::vec3(0.0f), glm::vec3(2.0f), LightType::Directional, {0.0f, -1.0f, 0.0f}});
  PathTraceOptions options;
  options.width = 1;
  options.height = 1;
  options.samples = 1;
  for (const auto& [q, expected] :
       std::vector<std::pair<glm::vec3, double>>{{{0.0f, 0.0f, 0.0f}, 0.0}, {{2.0f, 0.0f, 0.0f}, rho / kPi * 2.0}}) {
    const glm::mat4 side = glm::perspective(glm::radians(0.01f), 1.0f, 0.1f, 100.0f) *
                           glm::lookAt(q + glm::vec3(3.0f, 0.2f, 0.0f), q, glm::vec3(0.0f, 1.0f, 0.0f));
    EXPECT_NEAR(path_trace(scene, side, options).direct.at(0).x, expected, 1e-6) << q.x;
  }
}

}  // namespace
}  // namespace irvol
