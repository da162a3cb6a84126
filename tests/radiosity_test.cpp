// Radiosity reference: analytic form factors (Howell's catalogue), the point-light term, energy balance in a
// closed box, shadowing, the patch layout, and the comparison metrics.
#include <cmath>
#include <iostream>
#include <numeric>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "irvol/compare.hpp"
#include "irvol/error.hpp"
#include "irvol/radiosity.hpp"

namespace irvol {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// A quad (a, b, c, d) counter-clockwise seen from the side its normal points to, as two triangles.
void add_quad(Scene& scene, glm::vec3 a, glm::vec3 b, glm::vec3 c, glm::vec3 d, std::uint32_t material = 0) {
  const auto first = static_cast<std::uint32_t>(scene.positions.size());
  scene.positions.insert(scene.positions.end(), {a, b, c, d});
  scene.indices.insert(scene.indices.end(), {first, first + 1, first + 2, first, first + 2, first + 3});
  scene.triangle_material.insert(scene.triangle_material.end(), {material, material});
}

/// The same, wound so that its normal faces `towards`.
void add_quad_facing(Scene& scene, glm::vec3 a, glm::vec3 b, glm::vec3 c, glm::vec3 d, glm::vec3 towards) {
  if (glm::dot(glm::cross(b - a, c - a), towards - a) < 0.0f) std::swap(b, d);
  add_quad(scene, a, b, c, d);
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
    if (patch.triangle < first_block && patch.centre.y < 1e-3f &&
        (patch.centre.x < 0.25f || patch.centre.x > 0.65f || patch.centre.z < 0.25f || patch.centre.z > 0.65f)) {
      EXPECT_EQ(patch.exposed_area, patch.area) << "open floor counted as buried";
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

TEST(Radiosity, RefusesBadOptionsAndScenes) {
  Scene scene = with_material(glm::vec3(0.5f));
  add_quad(scene, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0});
  RadiosityOptions options;
  EXPECT_THROW(solve_radiosity(scene, options), UsageError);  // no lights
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

}  // namespace
}  // namespace irvol
