// The gather volume (docs/method.md section 12): the kernels against their C++ references on every device,
// and analytic answers: a closed box of uniform radiosity, energy conservation, a thin wall, a plate's indirect
// shadow, a point light's inverse-square falloff.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <vector>

#include <glm/geometric.hpp>

#include "cl/device_impl.hpp"
#include "irvol/gather.hpp"
#include "irvol/grid.hpp"
#include "irvol/reference.hpp"
#include "irvol/scene.hpp"
#include "irvol/surface_sources.hpp"
#include "irvol/surfaces.hpp"
#include "irvol/voxelize.hpp"
#include "surfaces/clearance.hpp"
#include "surfaces/ray_frame.hpp"
#include "test_scenes.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

/// Adds the box [lo, hi] of one material, wound to face inwards (or outwards with `outwards`).
void add_box(Scene& scene, const glm::vec3& lo, const glm::vec3& hi, std::uint32_t material, bool outwards = false) {
  const auto base = static_cast<std::uint32_t>(scene.positions.size());
  for (int c = 0; c < 8; ++c) {
    scene.positions.emplace_back((c & 1) ? hi.x : lo.x, (c & 2) ? hi.y : lo.y, (c & 4) ? hi.z : lo.z);
  }
  // Each face as four corners counter-clockwise seen from outside.
  const int faces[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (const auto& f : faces) {
    const std::uint32_t a = base + static_cast<std::uint32_t>(f[0]), b = base + static_cast<std::uint32_t>(f[1]),
                        c = base + static_cast<std::uint32_t>(f[2]), d = base + static_cast<std::uint32_t>(f[3]);
    if (outwards) {
      scene.indices.insert(scene.indices.end(), {a, b, c, a, c, d});
    } else {
      scene.indices.insert(scene.indices.end(), {a, c, b, a, d, c});
    }
    scene.triangle_material.insert(scene.triangle_material.end(), {material, material});
  }
}

using test::add_quad;

Scene closed_box(const glm::vec3& albedo) {
  Scene scene;
  scene.name = "closed box";
  scene.materials.push_back({"walls", albedo, glm::vec3(0.0f), false});
  add_box(scene, glm::vec3(0.0f), glm::vec3(1.0f), 0);
  return scene;
}

Light point_light(const glm::vec3& p) {
  Light light;
  light.position = p;
  light.color = glm::vec3(1.0f);
  return light;
}

double area_mean(const std::vector<glm::vec3>& values, const std::vector<float>& areas, int channel) {
  double sum = 0.0, area = 0.0;
  for (std::size_t s = 0; s < values.size(); ++s) {
    sum += static_cast<double>(values[s][channel]) * areas[s];
    area += areas[s];
  }
  return sum / area;
}

/// Largest |a - b| over max(|b|, floor), per channel.
float relative_difference(const std::vector<glm::vec3>& a, const std::vector<glm::vec3>& b, float floor) {
  float worst = 0.0f;
  for (std::size_t i = 0; i < a.size(); ++i) {
    for (int c = 0; c < 3; ++c) {
      worst = std::max(worst, std::fabs(a[i][c] - b[i][c]) / std::max(std::fabs(b[i][c]), floor));
    }
  }
  return worst;
}

float relative_difference(const std::vector<float>& a, const std::vector<float>& b, float floor) {
  float worst = 0.0f;
  for (std::size_t i = 0; i < a.size(); ++i)
    worst = std::max(worst, std::fabs(a[i] - b[i]) / std::max(std::fabs(b[i]), floor));
  return worst;
}

float largest_of(const std::vector<float>& values) {
  float largest = 0.0f;
  for (const float v : values) largest = std::max(largest, std::fabs(v));
  return largest;
}

/// A scene voxelized at `resolution`, its surface cells lit by its lights, and its gather volume settled.
struct SettledScene {
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  std::unique_ptr<SurfaceSources> sources;
  std::unique_ptr<GatherVolume> volume;
};

SettledScene settle(Device& device, const Scene& scene, int resolution, float tolerance) {
  SettledScene out;
  out.grid = fit_grid(scene.bounds(), resolution);
  out.solid = voxelize_reference(scene, out.grid);
  out.sources = std::make_unique<SurfaceSources>(device, scene, out.grid, out.solid);
  out.sources->set_lights(direct_lights(scene, out.grid));
  out.volume = std::make_unique<GatherVolume>(device, out.grid, out.solid, out.sources->cells());
  out.volume->set_direct(out.sources->direct());
  out.volume->settle(tolerance, 500);
  return out;
}

TEST(GatherRays, EveryRayInAClosedBoxMeetsAWall) {
  const Scene scene = closed_box(glm::vec3(0.5f));
  const GridSpec grid = fit_grid(scene.bounds(), 16);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells cells = find_surface_cells(scene, grid, solid);
  GatherOptions options;
  options.surface_rays = 32;
  options.probe_rays = 32;
  const GatherRays rays = reference_gather_rays(grid, solid, cells, options);
  ASSERT_EQ(rays.surface_hits.size(), cells.size() * 32);
  ASSERT_FALSE(rays.probe_cells.empty());
  for (const std::int32_t h : rays.surface_hits) ASSERT_GE(h, 0);
  // Probes inside the box meet its walls; those outside (the padding between box and grid edge) look outwards and
  // meet nothing in at least some directions.
  std::size_t inside = 0;
  for (std::size_t p = 0; p < rays.probe_cells.size(); ++p) {
    const std::int32_t c = rays.probe_cells[p];
    const glm::vec3 centre = grid.grid_to_world_point(
        glm::vec3(c % grid.dims.x, c / grid.dims.x % grid.dims.y, c / (grid.dims.x * grid.dims.y)) + 0.5f);
    if (glm::all(glm::greaterThan(centre, glm::vec3(0.0f))) && glm::all(glm::lessThan(centre, glm::vec3(1.0f)))) {
      ++inside;
      for (int r = 0; r < 32; ++r) ASSERT_GE(rays.probe_hits[p * 32 + static_cast<std::size_t>(r)], 0) << "probe " << c;
    }
  }
  EXPECT_GT(inside, 0u);
  // Every open cell is a probe or filled, once.
  std::size_t open = 0;
  for (const std::uint8_t s : solid) open += s == 0 ? 1 : 0;
  EXPECT_EQ(rays.probe_cells.size() + rays.fill_cells.size(), open);
}

TEST(GatherRays, SurfaceRaysAreCosineDistributedAndProbeRaysCoverTheSphere) {
  const std::vector<glm::vec3> cosine = cosine_ray_directions(4096);
  double mean_z = 0.0;
  for (const glm::vec3& d : cosine) {
    ASSERT_NEAR(glm::length(d), 1.0f, 1e-5f);
    ASSERT_GE(d.z, 0.0f);
    mean_z += d.z;
  }
  EXPECT_NEAR(mean_z / 4096.0, 2.0 / 3.0, 1e-3);  // E[cos] under the cosine density
  const std::vector<glm::vec3> sphere = sphere_ray_directions(4096);
  glm::dvec3 sum(0.0);
  for (const glm::vec3& d : sphere) {
    ASSERT_NEAR(glm::length(d), 1.0f, 1e-5f);
    sum += glm::dvec3(d);
  }
  EXPECT_LT(glm::length(sum) / 4096.0, 1e-3);
}

// Calibration: inside a closed box whose walls all have radiosity B, every surface receives B, and the field gives
// E = B for every normal at every surface (c0 = B exactly; c1 = 2B times the rays' mean direction, near 0).
TEST(GatherField, UniformRadiosityGivesThatIrradianceEverywhere) {
  const Scene scene = closed_box(glm::vec3(0.5f));
  const GridSpec grid = fit_grid(scene.bounds(), 20);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells cells = find_surface_cells(scene, grid, solid);
  const GatherRays rays = reference_gather_rays(grid, solid, cells, GatherOptions{});
  const glm::vec3 b(3.0f, 2.0f, 1.0f);
  const std::vector<glm::vec3> radiosity(cells.size(), b);
  for (const glm::vec3& e : reference_gather(rays, radiosity)) {
    ASSERT_NEAR(e.x, b.x, 1e-5f);
    ASSERT_NEAR(e.y, b.y, 1e-5f);
    ASSERT_NEAR(e.z, b.z, 1e-5f);
  }
  const std::vector<float> field =
      reference_surface_field(grid, rays, radiosity, reference_gather(rays, radiosity), cells.normal);
  const std::vector<glm::vec3> e = reference_gather_lookup(grid, solid, field, cells.position, cells.normal);
  for (std::size_t s = 0; s < e.size(); ++s) {
    ASSERT_NEAR(e[s].x / b.x, 1.0f, 0.02f) << "surface cell " << cells.cells[s];
    ASSERT_NEAR(e[s].y / b.y, 1.0f, 0.02f) << "surface cell " << cells.cells[s];
    ASSERT_NEAR(e[s].z / b.z, 1.0f, 0.02f) << "surface cell " << cells.cells[s];
  }
}

// Uniform radiosity B inside a closed box, aligned with the grid and turned (20 degrees about y, 10 about x, so that
// its faces cut the cells at every angle): the lookup on the walls, at points up to 1e-3 of a wall's size from its
// edges and corners, gives B within 2 % (the surface records hold what each surface cell gathered, here B, and the
// weights cover every point of a face, a corner's too); and no normal at any point in the box gets a negative
// irradiance.
TEST(GatherField, UniformRadiosityLooksUniformUpToTheEdgesOfTurnedFaces) {
  for (const float turn : {0.0f, 20.0f}) {
    SCOPED_TRACE("turned " + std::to_string(turn) + " degrees");
    Scene scene = closed_box(glm::vec3(0.5f));
    const float a = glm::radians(turn), b = glm::radians(0.5f * turn);
    for (glm::vec3& v : scene.positions) {
      glm::vec3 q = v - glm::vec3(0.5f);
      q = glm::vec3(std::cos(a) * q.x + std::sin(a) * q.z, q.y, -std::sin(a) * q.x + std::cos(a) * q.z);
      q = glm::vec3(q.x, std::cos(b) * q.y - std::sin(b) * q.z, std::sin(b) * q.y + std::cos(b) * q.z);
      v = q + glm::vec3(0.5f);
    }
    const GridSpec grid = fit_grid(scene.bounds(), 24);
    const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
    const SurfaceCells cells = find_surface_cells(scene, grid, solid);
    const GatherRays rays = reference_gather_rays(grid, solid, cells, GatherOptions{});
    const glm::vec3 radiance(3.0f, 2.0f, 1.0f);
    const std::vector<glm::vec3> radiosity(cells.size(), radiance);
    const std::vector<float> field =
        reference_surface_field(grid, rays, radiosity, reference_gather(rays, radiosity), cells.normal);
    std::vector<glm::vec3> points, normals;
    for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
      const glm::vec3 p0 = scene.positions[scene.indices[3 * t]], p1 = scene.positions[scene.indices[3 * t + 1]],
                      p2 = scene.positions[scene.indices[3 * t + 2]];
      const glm::vec3 n = glm::normalize(glm::cross(p1 - p0, p2 - p0));
      for (int i = 0; i <= 40; ++i) {
        for (int j = 0; i + j <= 40; ++j) {
          const float u = 0.001f + 0.998f * static_cast<float>(i) / 40.0f;
          const float v = 0.001f + 0.998f * static_cast<float>(j) / 40.0f;
          if (u + v > 0.999f) continue;
          points.push_back(p0 + u * (p1 - p0) + v * (p2 - p0));
          normals.push_back(n);
        }
      }
    }
    const std::vector<glm::vec3> e = reference_gather_lookup(grid, solid, field, points, normals);
    float worst = 0.0f;
    std::size_t worst_at = 0, over = 0;
    for (std::size_t q = 0; q < e.size(); ++q) {
      float off = 0.0f;
      for (int c = 0; c < 3; ++c) off = std::max(off, std::fabs(e[q][c] / radiance[c] - 1.0f));
      if (off > 0.02f) ++over;
      if (off > worst) worst = off, worst_at = q;
    }
    // Turned, a few surface cells at the box's corners lose up to 7 % of their rays through the staircase (9 of
    // 1798 here), and the points beside them read that: 19 of 9840.
    EXPECT_LE(over, turn == 0.0f ? 0u : e.size() / 200) << over << " of " << e.size() << " points off by over 2 %";
    EXPECT_LT(worst, turn == 0.0f ? 0.02f : 0.08f)
        << "at " << points[worst_at].x << ", " << points[worst_at].y << ", " << points[worst_at].z;
    // Any normal, anywhere in the box: never negative.
    std::uint32_t state = 12345u;
    const auto next = [&state] {
      state = state * 1664525u + 1013904223u;
      return static_cast<float>(state >> 8) / static_cast<float>(1u << 24);
    };
    std::vector<glm::vec3> anywhere, any_normal;
    for (int k = 0; k < 4000; ++k) {
      anywhere.push_back(glm::vec3(next(), next(), next()));
      any_normal.push_back(glm::normalize(glm::vec3(next() - 0.5f, next() - 0.5f, next() - 0.5f) + 1e-4f));
    }
    for (const glm::vec3& x : reference_gather_lookup(grid, solid, field, anywhere, any_normal)) {
      ASSERT_TRUE(x.x >= 0.0f && x.y >= 0.0f && x.z >= 0.0f) << x.x << " " << x.y << " " << x.z;
    }
  }
}

IRVOL_DEVICE_TEST_SUITE(GatherVolumeOnDevice);

// The kernels against the references on the built-in Cornell box (real light: emitter lights), both storages: the
// ray tables exactly (the same march on the same floats), the sums to float rounding, half storage to its
// precision.
TEST_P(GatherVolumeOnDevice, KernelsMatchTheReference) {
  Device& device = device_under_test();
  const Scene scene = load_scene("builtin:cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 20);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  SurfaceSources sources(device, scene, grid, solid);
  const std::vector<Light> lights = direct_lights(scene, grid);
  sources.set_lights(lights);
  const SurfaceCells& cells = sources.cells();
  GatherOptions options;
  options.surface_rays = 48;
  options.probe_rays = 40;
  const GatherRays expected = reference_gather_rays(grid, solid, cells, options);
  for (const Storage storage : {Storage::Float, Storage::Half}) {
    SCOPED_TRACE(to_string(storage));
    options.storage = storage;
    GatherVolume volume(device, grid, solid, cells, options);
    const GatherRays& got = volume.rays();
    ASSERT_EQ(got.probe_cells, expected.probe_cells);
    ASSERT_EQ(got.fill_cells, expected.fill_cells);
    ASSERT_EQ(got.surface_hits.size(), expected.surface_hits.size());
    ASSERT_EQ(got.probe_hits.size(), expected.probe_hits.size());
    EXPECT_EQ(got.surface_hits, expected.surface_hits);
    EXPECT_EQ(got.probe_hits, expected.probe_hits);
    EXPECT_EQ(got.surface_at, expected.surface_at);

    // First bounce: the radiosity albedo x direct, its field.
    volume.set_direct(sources.direct());
    std::vector<glm::vec3> b0(cells.size());
    for (std::size_t s = 0; s < cells.size(); ++s) b0[s] = cells.albedo[s] * sources.direct()[s];
    // Float: rounding of the same sums. Half: 11 significant bits of each stored coefficient, which interpolation
    // can combine into a small difference of large values, so its error is measured against the field's largest.
    const bool half = storage == Storage::Half;
    const float field_tolerance = half ? 2e-3f : 1e-5f;
    float largest = 0.0f;
    for (const glm::vec3& b : b0) largest = std::max({largest, b.x, b.y, b.z});
    ASSERT_GT(largest, 0.0f);
    EXPECT_LT(relative_difference(volume.radiosity(), b0, 1e-6f * largest), 1e-6f);
    // Nothing gathered yet: the surface records hold no light, only their normals.
    const std::vector<float> field0 =
        reference_surface_field(grid, expected, b0, std::vector<glm::vec3>(cells.size()), cells.normal);
    EXPECT_LT(relative_difference(volume.download_field(), field0, half ? largest_of(field0) : 1e-3f * largest),
              field_tolerance);

    // One bounce on the device against the reference's.
    volume.bounce();
    const std::vector<glm::vec3> e1 = reference_gather(expected, b0);
    std::vector<glm::vec3> b1(cells.size());
    for (std::size_t s = 0; s < cells.size(); ++s) b1[s] = cells.albedo[s] * (sources.direct()[s] + e1[s]);
    EXPECT_LT(relative_difference(volume.incident(), e1, 1e-6f * largest), 1e-5f);
    EXPECT_LT(relative_difference(volume.radiosity(), b1, 1e-6f * largest), 1e-5f);
    const std::vector<float> field1 = reference_surface_field(grid, expected, b1, e1, cells.normal);
    const std::vector<float> got_field = volume.download_field();
    EXPECT_LT(relative_difference(got_field, field1, half ? largest_of(field1) : 1e-3f * largest), field_tolerance);

    // The lookup of the device's own field, against the reference's lookup of the same field.
    const std::vector<glm::vec3> looked_up = volume.lookup(cells.position, cells.normal);
    const std::vector<glm::vec3> reference =
        reference_gather_lookup(grid, solid, got_field, cells.position, cells.normal, kGatherLookupOffset);
    EXPECT_LT(relative_difference(looked_up, reference, 1e-3f * largest), 1e-5f);

    // The lights model's field.
    volume.set_lights(lights);
    const std::vector<float> light_field = reference_light_field(grid, solid, cells, lights);
    const float brightest = largest_of(light_field);
    ASSERT_GT(brightest, 0.0f);
    EXPECT_LT(relative_difference(volume.download_field(), light_field, half ? brightest : 1e-4f * brightest),
              field_tolerance);
  }
}

// Empty-space skipping (the march jumps across bricks of 8^3 open cells) meets exactly the cells the plain march
// meets: the device's tables with it, and without it, equal the reference's (which marches cell by cell), on
// grids whose sizes are no multiple of the brick (partial bricks at the far edges) and with many empty bricks.
// update_geometry on a change its scenes rarely make: surface cells missing (so that solid cells with open faces
// take their neighbours'), others gone and back, a small block turned solid. The tables, the table of surface cells
// per cell among them, equal a fresh volume's and the reference's.
TEST_P(GatherVolumeOnDevice, UpdatedTablesEqualFreshOnesWhereCellsTakeTheirNeighbours) {
  Device& device = device_under_test();
  const Scene scene = load_scene("builtin:cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 30);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells all = find_surface_cells(scene, grid, solid);
  // The surface cells whose index passes `keep`, and per kept one its index in `all`.
  const auto subset = [&](auto keep, std::vector<std::int32_t>& origin) {
    SurfaceCells out;
    origin.clear();
    for (std::size_t s = 0; s < all.size(); ++s) {
      if (!keep(s)) continue;
      origin.push_back(static_cast<std::int32_t>(s));
      out.append(all, s);
    }
    return out;
  };
  std::vector<std::int32_t> origin_a, origin_b;
  const SurfaceCells a = subset([](std::size_t s) { return s % 7 != 0; }, origin_a);
  const SurfaceCells b = subset([](std::size_t s) { return s % 7 != 3; }, origin_b);
  std::vector<std::int32_t> index_in_a(all.size(), -1);
  for (std::size_t i = 0; i < origin_a.size(); ++i)
    index_in_a[static_cast<std::size_t>(origin_a[i])] = static_cast<std::int32_t>(i);
  std::vector<std::int32_t> previous;
  for (const std::int32_t o : origin_b) previous.push_back(index_in_a[static_cast<std::size_t>(o)]);
  std::vector<std::uint8_t> changed_solid = solid;
  const CellBox block{{12, 10, 12}, {14, 12, 14}};
  for (int k = block.lo.z; k <= block.hi.z; ++k)
    for (int j = block.lo.y; j <= block.hi.y; ++j)
      for (int i = block.lo.x; i <= block.hi.x; ++i) changed_solid[grid.index(i, j, k)] = 1;
  ASSERT_NE(changed_solid, solid) << "the block must lie in open space";

  GatherOptions options;
  options.surface_rays = 24;
  options.probe_rays = 24;
  GatherVolume volume(device, grid, solid, a, options);
  volume.update_geometry(changed_solid, b, previous, {block});
  const GatherVolume fresh(device, grid, changed_solid, b, options);
  const GatherRays expected = reference_gather_rays(grid, changed_solid, b, options);
  std::size_t taken_from_a_neighbour = 0;
  for (std::size_t c = 0; c < grid.cell_count(); ++c) {
    if (expected.surface_at[2 * c] >= 0 &&
        b.cells[static_cast<std::size_t>(expected.surface_at[2 * c])] != static_cast<std::int32_t>(c)) {
      ++taken_from_a_neighbour;
    }
  }
  EXPECT_GT(taken_from_a_neighbour, 100u);
  for (const GatherVolume* v : std::vector<const GatherVolume*>{&volume, &fresh}) {
    SCOPED_TRACE(v == &volume ? "updated" : "fresh");
    EXPECT_EQ(v->rays().surface_at, expected.surface_at);
    EXPECT_EQ(v->rays().surface_hits, expected.surface_hits);
    EXPECT_EQ(v->rays().probe_hits, expected.probe_hits);
    EXPECT_EQ(v->rays().probe_cells, expected.probe_cells);
  }
}

// The clearance field the march jumps by: the kernel's passes equal the breadth-first reference, on the Cornell box and
// on a mask of scattered solid boxes; after the mask changes in a few boxes, the update of those boxes equals the
// reference on the new mask (it recomputes only what the changes can reach).
TEST_P(GatherVolumeOnDevice, ClearanceFieldEqualsItsReferenceAndUpdatesExactly) {
  Device& device = device_under_test();
  Device::Impl& impl = device.impl();
  const auto on_device = [&](const std::vector<std::uint8_t>& mask, ClearanceField& field,
                             const std::vector<CellBox>* changed) {
    DeviceBuffer<cl_uchar> buffer(impl, mask.size());
    buffer.write(impl.queue, std::vector<cl_uchar>(mask.begin(), mask.end()));
    if (changed) {
      field.update(impl, buffer.get(), *changed);
    } else {
      field.compute(impl, buffer.get());
    }
    return field.download(impl);
  };
  const Scene scene = load_scene("builtin:cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 45);
  const std::vector<std::uint8_t> cornell = voxelize_reference(scene, grid);
  {
    ClearanceField field(impl, grid.dims);
    EXPECT_EQ(on_device(cornell, field, nullptr), reference_clearance(grid.dims, cornell, kClearanceMax));
  }
  // Scattered boxes in an odd-sized grid wider than two clamps along x, then some moved.
  const glm::ivec3 dims(71, 23, 30);
  std::vector<std::uint8_t> mask(static_cast<std::size_t>(dims.x) * dims.y * dims.z, 0);
  const auto index = [&](int i, int j, int k) { return static_cast<std::size_t>(i + dims.x * (j + dims.y * k)); };
  const auto set_box = [&](std::vector<std::uint8_t>& m, glm::ivec3 lo, glm::ivec3 hi, std::uint8_t v) {
    for (int k = lo.z; k <= hi.z; ++k)
      for (int j = lo.y; j <= hi.y; ++j)
        for (int i = lo.x; i <= hi.x; ++i) m[index(i, j, k)] = v;
  };
  set_box(mask, {3, 4, 5}, {5, 6, 9}, 1);
  set_box(mask, {40, 0, 0}, {40, 22, 29}, 2);  // a wall with a door
  set_box(mask, {40, 8, 10}, {40, 14, 18}, 0);
  set_box(mask, {60, 20, 27}, {70, 22, 29}, 1);
  ClearanceField field(impl, dims);
  const std::vector<std::uint8_t> expected = reference_clearance(dims, mask, kClearanceMax);
  EXPECT_EQ(on_device(mask, field, nullptr), expected);
  EXPECT_EQ(*std::max_element(expected.begin(), expected.end()), kClearanceMax) << "the clamp must be reached";
  std::vector<std::uint8_t> moved = mask;
  set_box(moved, {3, 4, 5}, {5, 6, 9}, 0);
  set_box(moved, {8, 4, 5}, {10, 6, 9}, 1);      // the small box moved along x
  set_box(moved, {40, 8, 10}, {40, 14, 18}, 3);  // the door closed
  const std::vector<CellBox> changed = {CellBox{{3, 4, 5}, {10, 6, 9}}, CellBox{{40, 8, 10}, {40, 14, 18}}};
  EXPECT_EQ(on_device(moved, field, &changed), reference_clearance(dims, moved, kClearanceMax));
}

TEST_P(GatherVolumeOnDevice, EmptySpaceSkippingMeetsTheSameCells) {
  Device& device = device_under_test();
  for (const auto& [name, resolution] : {std::pair<std::string, int>{"cornell", 41}, {"cornell", 66}}) {
    SCOPED_TRACE(name + " at " + std::to_string(resolution));
    const Scene scene = load_scene("builtin:" + name);
    const GridSpec grid = fit_grid(scene.bounds(), resolution);
    const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
    const SurfaceCells cells = find_surface_cells(scene, grid, solid);
    // The bricks the march can jump: every cell open.
    std::size_t empty = 0, bricks = 0;
    for (int bz = 0; bz < grid.dims.z; bz += 8) {
      for (int by = 0; by < grid.dims.y; by += 8) {
        for (int bx = 0; bx < grid.dims.x; bx += 8) {
          bool open = true;
          for (int k = bz; k < std::min(bz + 8, grid.dims.z); ++k) {
            for (int j = by; j < std::min(by + 8, grid.dims.y); ++j) {
              for (int i = bx; i < std::min(bx + 8, grid.dims.x); ++i) open = open && solid[grid.index(i, j, k)] == 0;
            }
          }
          ++bricks;
          if (open) ++empty;
        }
      }
    }
    ASSERT_GT(empty, bricks / 4) << "the scene must leave bricks for the march to jump";
    GatherOptions options;
    options.surface_rays = 40;
    options.probe_rays = 40;
    const GatherRays expected = reference_gather_rays(grid, solid, cells, options);
    for (const bool skipping : {true, false}) {
      SCOPED_TRACE(skipping ? "skipping" : "cell by cell");
      options.empty_space_skipping = skipping;
      GatherVolume volume(device, grid, solid, cells, options);
      EXPECT_EQ(volume.rays().surface_hits, expected.surface_hits);
      EXPECT_EQ(volume.rays().probe_hits, expected.probe_hits);
    }
  }
}

// Energy conservation: in a closed box of uniform albedo rho every reflected ray lands on a wall again, so the mean
// irradiance with all bounces is E_direct / (1 - rho). The cells along the box's edges and corners take fewer rays
// than their area merits (docs/accuracy.md): measured +0.15 / +0.28 / +0.44 % at 32 cells for rho 0.3 / 0.5 / 0.7
// (with one mean surface cell per edge and rays from 0.75 cells off the walls +0.9 / +1.5 / +2.2 %), hence 0.8 %.
TEST_P(GatherVolumeOnDevice, ClosedBoxOfUniformAlbedoConservesEnergy) {
  Device& device = device_under_test();
  const glm::vec3 rho(0.3f, 0.5f, 0.7f);
  Scene scene = closed_box(rho);
  scene.lights.push_back(point_light({0.37f, 0.61f, 0.45f}));
  const GridSpec grid = fit_grid(scene.bounds(), 32);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  SurfaceSources sources(device, scene, grid, solid);
  sources.set_lights(direct_lights(scene, grid));
  const SurfaceCells& cells = sources.cells();
  GatherVolume volume(device, grid, solid, cells);
  volume.set_direct(sources.direct());
  const ConvergenceReport report = volume.settle(1e-6f, 500);
  EXPECT_TRUE(report.converged) << report.updates << " bounces";
  const std::vector<glm::vec3> incident = volume.incident();
  std::vector<glm::vec3> total(cells.size());
  for (std::size_t s = 0; s < cells.size(); ++s) total[s] = sources.direct()[s] + incident[s];
  for (int c = 0; c < 3; ++c) {
    const double expected = area_mean(sources.direct(), cells.area, c) / (1.0 - rho[c]);
    EXPECT_NEAR(area_mean(total, cells.area, c) / expected, 1.0, 0.008) << "channel " << c;
  }
}

// A wall thinner than a cell between a lit room and a dark one: the dark side gets no light, directly or through
// the volume (issue goal: at most 1 % of the lit side's).
TEST_P(GatherVolumeOnDevice, ThinWallKeepsTheDarkRoomDark) {
  Device& device = device_under_test();
  Scene scene;
  scene.name = "two rooms";
  scene.materials.push_back({"walls", glm::vec3(0.7f), glm::vec3(0.0f), false});
  scene.materials.push_back({"partition", glm::vec3(0.7f), glm::vec3(0.0f), true});
  add_box(scene, glm::vec3(0.0f), glm::vec3(2.0f, 1.0f, 1.0f), 0);
  const float x = 1.037f;  // not on a cell boundary
  add_quad(scene, {x, 0.0f, 0.0f}, {x, 1.0f, 0.0f}, {x, 1.0f, 1.0f}, {x, 0.0f, 1.0f}, 1);
  scene.lights.push_back(point_light({0.5f, 0.6f, 0.5f}));
  const SettledScene settled = settle(device, scene, 40, 1e-5f);
  const SurfaceSources& sources = *settled.sources;
  const GatherVolume& volume = *settled.volume;
  // Points on both faces of the partition, each looked up with its own side's normal.
  std::vector<glm::vec3> lit_points, dark_points, lit_normals, dark_normals;
  for (int j = 1; j < 10; ++j) {
    for (int k = 1; k < 10; ++k) {
      const glm::vec3 p(x, 0.1f * static_cast<float>(j), 0.1f * static_cast<float>(k));
      lit_points.push_back(p);
      lit_normals.emplace_back(-1.0f, 0.0f, 0.0f);
      dark_points.push_back(p);
      dark_normals.emplace_back(1.0f, 0.0f, 0.0f);
    }
  }
  const std::vector<glm::vec3> lit = volume.lookup(lit_points, lit_normals);
  const std::vector<glm::vec3> dark = volume.lookup(dark_points, dark_normals);
  double lit_sum = 0.0, dark_sum = 0.0;
  for (std::size_t i = 0; i < lit.size(); ++i) {
    lit_sum += lit[i].x + lit[i].y + lit[i].z;
    dark_sum += dark[i].x + dark[i].y + dark[i].z;
  }
  ASSERT_GT(lit_sum, 0.0);
  EXPECT_LE(dark_sum / lit_sum, 0.01);
  std::cout << "dark side over lit side: " << dark_sum / lit_sum << "\n";
  // And no surface cell of the dark room receives direct or bounced light.
  const SurfaceCells& cells = sources.cells();
  const std::vector<glm::vec3> incident = volume.incident();
  for (std::size_t s = 0; s < cells.size(); ++s) {
    if (cells.position[s].x > x + 0.01f && cells.normal[s].x > -0.5f) {
      const glm::vec3 d = sources.direct()[s], e = incident[s];
      ASSERT_EQ(d.x + d.y + d.z + e.x + e.y + e.z, 0.0f) << "surface cell " << cells.cells[s];
    }
  }
}

// A plate above the floor of a closed box lit from above: the floor under it gets no direct light and less indirect
// light than the open floor, whose upper hemisphere holds the lit ceiling's and walls' light where the floor under
// the plate sees the plate's unlit underside (an indirect shadow the isotropic diffusion cannot make).
TEST_P(GatherVolumeOnDevice, PlateCastsAnIndirectShadow) {
  Device& device = device_under_test();
  Scene scene;
  scene.name = "plate";
  scene.materials.push_back({"walls", glm::vec3(0.6f), glm::vec3(0.0f), false});
  add_box(scene, glm::vec3(0.0f), glm::vec3(1.0f), 0);
  add_box(scene, glm::vec3(0.1f, 0.15f, 0.1f), glm::vec3(0.5f, 0.2f, 0.5f), 0, true);
  scene.lights.push_back(point_light({0.5f, 0.9f, 0.5f}));
  const SettledScene settled = settle(device, scene, 40, 1e-5f);
  const GatherVolume& volume = *settled.volume;
  const glm::vec3 up(0.0f, 1.0f, 0.0f);
  const std::vector<glm::vec3> e =
      volume.lookup({{0.3f, 0.0f, 0.3f}, {0.75f, 0.0f, 0.75f}, {0.3f, 0.0f, 0.75f}}, {up, up, up});
  const float under = e[0].x, open = e[1].x;
  ASSERT_GT(open, 0.0f);
  EXPECT_LT(under / open, 0.5f) << "under the plate " << under << ", open floor " << open;
  std::cout << "floor under the plate over open floor: " << under / open << "\n";
  EXPECT_GT(under, 0.0f);  // light still reaches it from the walls between plate and floor
}

// The lights model: a point light's field in an empty (open) grid falls off as r^-2 (the goal: the exponent
// fitted from 4 to 16 cells within 0.2 of -2; the diffusion's final kernel gives -1.4).
TEST_P(GatherVolumeOnDevice, PointLightFallsOffAsTheInverseSquare) {
  Device& device = device_under_test();
  Scene scene;
  scene.name = "floor";
  scene.materials.push_back({"floor", glm::vec3(0.5f), glm::vec3(0.0f), false});
  add_quad(scene, {0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 1.0f}, {1.0f, 0.0f, 1.0f}, {1.0f, 0.0f, 0.0f}, 0);
  add_quad(scene, {0.0f, 1.0f, 0.0f}, {1.0f, 1.0f, 0.0f}, {1.0f, 1.0f, 1.0f}, {0.0f, 1.0f, 1.0f}, 0);
  const GridSpec grid = fit_grid(scene.bounds(), 40);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells cells = find_surface_cells(scene, grid, solid);
  const glm::vec3 light_at = grid.grid_to_world_point(glm::vec3(20.5f, 20.5f, 2.5f));
  GatherVolume volume(device, grid, solid, cells);
  volume.set_lights({point_light(light_at)});
  // Along +z from the light, normals facing it.
  std::vector<glm::vec3> points, normals;
  std::vector<double> log_r;
  for (int d = 4; d <= 16; ++d) {
    points.push_back(grid.grid_to_world_point(glm::vec3(20.5f, 20.5f, 2.5f + static_cast<float>(d))));
    normals.emplace_back(0.0f, 0.0f, -1.0f);
    log_r.push_back(std::log(static_cast<double>(d)));
  }
  const std::vector<glm::vec3> e = volume.lookup(points, normals, 0.0f);
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  const double n = static_cast<double>(e.size());
  for (std::size_t i = 0; i < e.size(); ++i) {
    ASSERT_GT(e[i].x, 0.0f);
    const double y = std::log(static_cast<double>(e[i].x));
    sx += log_r[i], sy += y, sxx += log_r[i] * log_r[i], sxy += log_r[i] * y;
  }
  const double exponent = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  EXPECT_NEAR(exponent, -2.0, 0.2);
  std::cout << "fitted falloff exponent: " << exponent << "\n";
}

/// Whether the ray o + t d meets triangle (a, b, c) at t > 1e-3 (Moller-Trumbore).
bool ray_meets_triangle(const glm::vec3& o, const glm::vec3& d, const glm::vec3& a, const glm::vec3& b,
                        const glm::vec3& c) {
  const glm::vec3 e1 = b - a, e2 = c - a, p = glm::cross(d, e2);
  const float det = glm::dot(e1, p);
  if (std::fabs(det) < 1e-12f) return false;
  const float inv = 1.0f / det;
  const glm::vec3 t = o - a;
  const float u = glm::dot(t, p) * inv;
  if (u < 0.0f || u > 1.0f) return false;
  const glm::vec3 q = glm::cross(t, e1);
  const float v = glm::dot(d, q) * inv;
  if (v < 0.0f || u + v > 1.0f) return false;
  return glm::dot(e2, q) * inv > 1e-3f;
}

// Openings keep their size: the share of each face's gather rays that leave the Cornell box through its open front
// is that of the same rays (same starts, same directions) cast against the scene's triangles, within 2 % on every
// face (measured: 0.4 % at most; with every solid cell blocking, 3 to 9 %), and the error summed over the faces is
// under a fifth of that of the march in which every solid cell blocks.
TEST(GatherRays, RaysLeaveThroughOpeningsAsOftenAsAgainstTheTriangles) {
  const Scene scene = load_scene("builtin:cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 64);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells cells = find_surface_cells(scene, grid, solid);
  GatherOptions options;
  options.surface_rays = 64;
  const GatherRays rays = reference_gather_rays(grid, solid, cells, options);
  const std::vector<std::int32_t> whole_cells(solid.begin(), solid.end());  // nonzero: blocks
  const std::vector<glm::vec3> local = cosine_ray_directions(options.surface_rays);
  const auto sr = static_cast<std::size_t>(options.surface_rays);
  const glm::vec3 faces[] = {{0, 1, 0}, {0, -1, 0}, {0, 0, -1}, {1, 0, 0}, {-1, 0, 0}};
  double error = 0.0, whole_error = 0.0;
  for (const glm::vec3& face : faces) {
    double n = 0.0, left = 0.0, left_triangles = 0.0, left_whole = 0.0;
    for (std::size_t s = 0; s < cells.size(); ++s) {
      if (cells.occluder_planes[s] != 1 || glm::dot(cells.normal[s], face) < 0.999f) continue;
      const surfaces::Frame f = surfaces::gather_ray_frame(grid, solid, cells, s);
      const glm::vec3 o = grid.grid_to_world_point(f.start);
      for (std::size_t r = 0; r < sr; ++r) {
        const glm::vec3 d = surfaces::frame_direction(f, local[r]);
        n += 1.0;
        left += rays.surface_hits[s * sr + r] < 0 ? 1.0 : 0.0;
        bool met = false;
        for (std::size_t t = 0; t < scene.triangle_count() && !met; ++t) {
          met =
              ray_meets_triangle(o, d, scene.positions[scene.indices[3 * t]], scene.positions[scene.indices[3 * t + 1]],
                                 scene.positions[scene.indices[3 * t + 2]]);
        }
        left_triangles += met ? 0.0 : 1.0;
        // Every solid cell blocks (the start cell never does): the march without sub-cell occluders.
        glm::vec3 p = f.start;
        const glm::ivec3 start_cell(glm::floor(p));
        bool blocked = false;
        for (int k = 0; k < 4 * (grid.dims.x + grid.dims.y + grid.dims.z) && !blocked; ++k) {
          p += 0.25f * d;
          const glm::ivec3 c(glm::floor(p));
          if (!grid.inside(c.x, c.y, c.z)) break;
          blocked = c != start_cell && whole_cells[grid.index(c.x, c.y, c.z)] != 0;
        }
        left_whole += blocked ? 0.0 : 1.0;
      }
    }
    ASSERT_GT(n, 1000.0);
    SCOPED_TRACE("face facing " + std::to_string(face.x) + "," + std::to_string(face.y) + "," + std::to_string(face.z));
    std::printf("rays leaving: %.4f, against the triangles %.4f, every solid cell blocking %.4f\n", left / n,
                left_triangles / n, left_whole / n);
    EXPECT_NEAR(left / left_triangles, 1.0, 0.02);
    error += std::fabs(left - left_triangles) / n;
    whole_error += std::fabs(left_whole - left_triangles) / n;
  }
  EXPECT_LT(error, 0.2 * whole_error);
}

}  // namespace
}  // namespace irvol
