// Surface cells and their direct light (docs/method.md section 10): the cells' areas, albedo, normals; the direct
// light of point, directional, spot and emitter lights against analytic values; the device against the reference.
//
// Tolerances: the analytic checks 1e-4 relative (float arithmetic), the emitter's pieces against the exact
// irradiance of the square 2 %; the device against the reference 1e-5 relative, with no cell's visibility
// different (both perform the same float operations in the same order, division and sqrt correctly rounded
// where the device offers it, so on PoCL and rusticl they agree bit for bit).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <iostream>
#include <map>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/vec3.hpp>

#include "irvol/grid.hpp"
#include "irvol/reference.hpp"
#include "irvol/scene.hpp"
#include "irvol/surfaces.hpp"
#include "irvol/voxelize.hpp"
#include "test_scenes.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// A grid of `dims` cubic cells of `cell` world units whose corner (0, 0, 0) is at `origin`.
GridSpec make_grid(const glm::ivec3& dims, float cell, const glm::vec3& origin = glm::vec3(0.0f)) {
  GridSpec grid;
  grid.dims = dims;
  grid.cell_size = cell;
  grid.grid_to_world = glm::scale(glm::translate(glm::mat4(1.0f), origin), glm::vec3(cell));
  return grid;
}

/// Adds a material and returns its index.
std::uint32_t add_material(Scene& scene, const glm::vec3& base, const glm::vec3& emission = glm::vec3(0.0f),
                           bool double_sided = false) {
  scene.materials.push_back({"m" + std::to_string(scene.materials.size()), base, emission, double_sided});
  return static_cast<std::uint32_t>(scene.materials.size() - 1);
}

using test::add_quad;

/// A horizontal rectangle [x0, x1] x [y0, y1] at height z, facing +z (up) or -z.
void add_horizontal(Scene& scene, float x0, float x1, float y0, float y1, float z, bool up, std::uint32_t material) {
  const glm::vec3 a(x0, y0, z), b(x1, y0, z), c(x1, y1, z), d(x0, y1, z);
  if (up) {
    add_quad(scene, a, b, c, d, material);
  } else {
    add_quad(scene, a, d, c, b, material);
  }
}

/// The closed axis-aligned box [lo, hi], faces wound outwards (inwards with `inward`).
void add_box(Scene& scene, const glm::vec3& lo, const glm::vec3& hi, std::uint32_t material, bool inward = false,
             std::uint32_t top_material = 0xffffffffu) {
  const glm::vec3 p[8] = {{lo.x, lo.y, lo.z}, {hi.x, lo.y, lo.z}, {hi.x, hi.y, lo.z}, {lo.x, hi.y, lo.z},
                          {lo.x, lo.y, hi.z}, {hi.x, lo.y, hi.z}, {hi.x, hi.y, hi.z}, {lo.x, hi.y, hi.z}};
  // Outward counter-clockwise: -z, +z, -y, +y, -x, +x.
  const int faces[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4}, {3, 7, 6, 2}, {0, 4, 7, 3}, {1, 2, 6, 5}};
  for (int f = 0; f < 6; ++f) {
    const std::uint32_t m = f == 1 && top_material != 0xffffffffu ? top_material : material;
    const int* q = faces[f];
    if (inward) {
      add_quad(scene, p[q[0]], p[q[3]], p[q[2]], p[q[1]], m);
    } else {
      add_quad(scene, p[q[0]], p[q[1]], p[q[2]], p[q[3]], m);
    }
  }
}

Scene empty_scene() {
  Scene scene;
  scene.name = "test";
  return scene;
}

double total_area(const SurfaceCells& s) {
  double sum = 0.0;
  for (float a : s.area) sum += a;
  return sum;
}

void expect_near_vec3(const glm::vec3& got, const glm::vec3& want, double tolerance, const std::string& what) {
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], want[c], tolerance) << what << " channel " << c;
}

/// Relative difference of two irradiances against the larger of their magnitudes (and `floor`).
double relative_difference(const glm::vec3& a, const glm::vec3& b, double floor) {
  double worst = 0.0;
  for (int c = 0; c < 3; ++c) {
    const double scale = std::max({std::fabs(static_cast<double>(a[c])), std::fabs(static_cast<double>(b[c])), floor});
    worst = std::max(worst, std::fabs(static_cast<double>(a[c]) - static_cast<double>(b[c])) / scale);
  }
  return worst;
}

TEST(SurfaceCells, AxisAlignedQuadHasItsAreaAlbedoEmissionAndNormal) {
  Scene scene = empty_scene();
  const glm::vec3 base(0.2f, 0.4f, 0.6f), emission(1.0f, 2.0f, 3.0f);
  const std::uint32_t m = add_material(scene, base, emission);
  // World = 2 x grid + (1, -3, 0.5): the areas scale by 4.
  const GridSpec grid = make_grid({16, 16, 16}, 2.0f, {1.0f, -3.0f, 0.5f});
  const float x0 = 1.0f + 2.0f * 2.2f, x1 = 1.0f + 2.0f * 10.7f;
  const float y0 = -3.0f + 2.0f * 3.1f, y1 = -3.0f + 2.0f * 9.9f;
  const float z = 0.5f + 2.0f * 8.3f;
  add_horizontal(scene, x0, x1, y0, y1, z, true, m);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells s = find_surface_cells(scene, grid, solid);
  ASSERT_EQ(s.size(), 9u * 7u);  // cells 2..10 by 3..9 in layer 8
  const double want = static_cast<double>(x1 - x0) * static_cast<double>(y1 - y0);
  EXPECT_NEAR(total_area(s), want, 1e-5 * want);
  for (std::size_t c = 0; c < s.size(); ++c) {
    EXPECT_EQ(static_cast<std::size_t>(s.cells[c]) / (16 * 16), 8u);
    expect_near_vec3(s.albedo[c], base, 1e-6, "albedo");
    expect_near_vec3(s.emission[c], emission, 1e-6, "emission");
    expect_near_vec3(s.normal[c], glm::vec3(0.0f, 0.0f, 1.0f), 1e-6, "normal");
    EXPECT_NEAR(s.position[c].z, z, 1e-4);
    EXPECT_EQ(s.double_sided[c], 0);
    EXPECT_EQ(s.open_faces[c] & 0x30, 0x30);  // a sheet in the open: open above and below
    if (c > 0) {
      EXPECT_LT(s.cells[c - 1], s.cells[c]);
    }
  }
  // An inner cell holds a whole cell's face of area: 2 x 2 world units, centred in the cell.
  const auto inner = std::find(s.cells.begin(), s.cells.end(), static_cast<std::int32_t>(grid.index(5, 5, 8)));
  ASSERT_NE(inner, s.cells.end());
  const std::size_t c = static_cast<std::size_t>(inner - s.cells.begin());
  EXPECT_NEAR(s.area[c], 4.0f, 1e-5);
  EXPECT_EQ(s.open_faces[c], 0x30);  // its neighbours in the sheet are solid
  expect_near_vec3(s.position[c], grid.grid_to_world_point({5.5f, 5.5f, 8.3f}), 1e-4, "position");
}

// A quad in the face between two cell layers belongs to the layer on its front side (the one behind may lie inside
// a wall, with no open face); double-sided, half to each.
TEST(SurfaceCells, QuadInACellFaceBelongsToTheCellsInFrontOfIt) {
  for (const bool double_sided : {false, true}) {
    SCOPED_TRACE(double_sided ? "double-sided" : "one-sided");
    Scene scene = empty_scene();
    const std::uint32_t m = add_material(scene, glm::vec3(0.5f));
    scene.materials[m].double_sided = double_sided;
    add_horizontal(scene, 2.5f, 6.5f, 2.5f, 5.5f, 4.0f, true, m);  // facing +z, in the face of layers 3 and 4
    const GridSpec grid = make_grid({10, 10, 10}, 1.0f);
    const SurfaceCells s = find_surface_cells(scene, grid, voxelize_reference(scene, grid));
    EXPECT_NEAR(total_area(s), 12.0, 1e-5);
    double below = 0.0, above = 0.0;
    for (std::size_t c = 0; c < s.size(); ++c)
      (static_cast<std::size_t>(s.cells[c]) / 100 == 3 ? below : above) += s.area[c];
    EXPECT_NEAR(above, double_sided ? 6.0 : 12.0, 1e-5);
    EXPECT_NEAR(below, double_sided ? 6.0 : 0.0, 1e-5);
  }
}

TEST(SurfaceCells, ClosedBoxHasItsSurfaceAreaAndOutwardNormals) {
  Scene scene = empty_scene();
  add_box(scene, {2.3f, 2.6f, 3.1f}, {9.4f, 8.2f, 7.7f}, add_material(scene, glm::vec3(0.7f)));
  const GridSpec grid = make_grid({12, 11, 11}, 1.0f);
  std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  fill_interior(solid, grid.dims);
  const SurfaceCells s = find_surface_cells(scene, grid, solid);
  const double dx = 9.4 - 2.3, dy = 8.2 - 2.6, dz = 7.7 - 3.1;
  EXPECT_NEAR(total_area(s), 2.0 * (dx * dy + dy * dz + dz * dx), 1e-4);
  // The cell in the middle of the top face (cells 2..9 by 2..8 by 3..7) faces +z; that of the -x face, -x.
  for (const auto& [cell, normal] :
       {std::pair{glm::ivec3(5, 5, 7), glm::vec3(0, 0, 1)}, std::pair{glm::ivec3(2, 5, 5), glm::vec3(-1, 0, 0)}}) {
    const auto it =
        std::find(s.cells.begin(), s.cells.end(), static_cast<std::int32_t>(grid.index(cell.x, cell.y, cell.z)));
    ASSERT_NE(it, s.cells.end());
    const std::size_t c = static_cast<std::size_t>(it - s.cells.begin());
    expect_near_vec3(s.normal[c], normal, 1e-6, "normal");
  }
}

// A box standing on a slab, as the corridor's walls stand on its floor: the slab's top under the box and the box's
// bottom lie in one plane facing each other, buried; along the concave edges between the box's sides and the
// slab's top the strips of both surfaces nearest the edge lie in cells with no open face neighbour, and go to the
// surface cells beside them. The surface cells hold exactly the exposed area, filled or not.
TEST(SurfaceCells, BoxStandingOnASlabHasItsExposedArea) {
  for (const bool fill : {false, true}) {
    SCOPED_TRACE(fill ? "interiors filled" : "interiors open");
    Scene scene = empty_scene();
    const std::uint32_t m = add_material(scene, glm::vec3(0.7f));
    const glm::vec3 slab_lo(0.6f, 0.7f, 1.2f), slab_hi(11.3f, 11.4f, 2.3f);
    const glm::vec3 box_lo(3.3f, 4.2f, 2.3f), box_hi(7.6f, 8.9f, 6.7f);
    add_box(scene, slab_lo, slab_hi, m);
    add_box(scene, box_lo, box_hi, m);
    const GridSpec grid = make_grid({12, 12, 8}, 1.0f);
    std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
    if (fill) fill_interior(solid, grid.dims);
    const SurfaceCells s = find_surface_cells(scene, grid, solid);
    const auto box_area = [](const glm::vec3& lo, const glm::vec3& hi) {
      const glm::dvec3 d = glm::dvec3(hi) - glm::dvec3(lo);
      return 2.0 * (d.x * d.y + d.y * d.z + d.z * d.x);
    };
    const double footprint = (static_cast<double>(box_hi.x) - box_lo.x) * (static_cast<double>(box_hi.y) - box_lo.y);
    const double exposed = box_area(slab_lo, slab_hi) + box_area(box_lo, box_hi) - 2.0 * footprint;
    EXPECT_NEAR(total_area(s), exposed, 1e-4 * exposed);
    // The box's -x side reaches down to the slab: its cells in the layer above the slab's top hold the strip
    // down to z = 2.3 from the layer below, so their centroids lie below their cells' centres.
    const auto it = std::find(s.cells.begin(), s.cells.end(), static_cast<std::int32_t>(grid.index(3, 6, 3)));
    ASSERT_NE(it, s.cells.end());
    const std::size_t c = static_cast<std::size_t>(it - s.cells.begin());
    expect_near_vec3(s.normal[c], glm::vec3(-1.0f, 0.0f, 0.0f), 1e-6, "normal");
    EXPECT_NEAR(s.area[c], 1.7, 1e-5);  // z 2.3 .. 4
    EXPECT_NEAR(s.position[c].z, 3.15, 1e-4);
  }
}

TEST(SurfaceCells, DoubleSidedPiecesTurnTowardsOpenFaces) {
  // A box wound inwards, filled: its cells are open only outwards. Single-sided, the normals point inwards as
  // wound; double-sided, they turn outwards.
  for (bool double_sided : {false, true}) {
    Scene scene = empty_scene();
    add_box(scene, {2.3f, 2.6f, 3.1f}, {9.4f, 8.2f, 7.7f}, add_material(scene, glm::vec3(0.7f), {}, double_sided),
            true);
    const GridSpec grid = make_grid({12, 11, 11}, 1.0f);
    std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
    fill_interior(solid, grid.dims);
    const SurfaceCells s = find_surface_cells(scene, grid, solid);
    const auto it = std::find(s.cells.begin(), s.cells.end(), static_cast<std::int32_t>(grid.index(5, 5, 7)));
    ASSERT_NE(it, s.cells.end());
    const std::size_t c = static_cast<std::size_t>(it - s.cells.begin());
    EXPECT_EQ(s.double_sided[c], double_sided ? 1 : 0);
    EXPECT_EQ(s.open_faces[c], 1u << 5);  // only +z
    expect_near_vec3(s.normal[c], glm::vec3(0.0f, 0.0f, double_sided ? 1.0f : -1.0f), 1e-6, "normal");
  }
}

// A double-sided sheet with open space on both sides is two surfaces, as in radiosity: each of its cells holds
// two surface cells, one per side, each one-sided, facing its way and open towards it, each with the sheet's area.
TEST(SurfaceCells, DoubleSidedSheetInTheOpenHasTwoSides) {
  Scene scene = empty_scene();
  const std::uint32_t m = add_material(scene, glm::vec3(0.5f), {}, true);
  add_horizontal(scene, 2.5f, 6.5f, 2.5f, 5.5f, 4.3f, true, m);
  const GridSpec grid = make_grid({10, 10, 10}, 1.0f);
  const SurfaceCells s = find_surface_cells(scene, grid, voxelize_reference(scene, grid));
  EXPECT_NEAR(total_area(s), 2.0 * 12.0, 1e-5);
  ASSERT_EQ(s.size() % 2, 0u);
  double up = 0.0, down = 0.0;
  for (std::size_t c = 0; c < s.size(); ++c) {
    if (c > 0) {
      EXPECT_LE(s.cells[c - 1], s.cells[c]);
    }
    EXPECT_EQ(s.double_sided[c], 0);
    const bool faces_up = s.normal[c].z > 0.5f;
    expect_near_vec3(s.normal[c], glm::vec3(0.0f, 0.0f, faces_up ? 1.0f : -1.0f), 1e-6, "normal");
    EXPECT_EQ(s.open_faces[c], faces_up ? 1u << 5 : 1u << 4);  // +z or -z only
    (faces_up ? up : down) += s.area[c];
  }
  EXPECT_NEAR(up, 12.0, 1e-5);
  EXPECT_NEAR(down, 12.0, 1e-5);
}

/// The form factor from a differential area to a parallel rectangle with one corner straight above it, X and Y
/// its sides over the distance (Howell's catalogue, B-3).
double corner_rectangle_form_factor(double x, double y) {
  const double ax = std::sqrt(1.0 + x * x), ay = std::sqrt(1.0 + y * y);
  return (x / ax * std::atan(y / ax) + y / ay * std::atan(x / ay)) / (2.0 * kPi);
}

// The share of a surface cell's reflected light that meets a surface: nothing above an open plate; under a parallel
// square, the form factor from the cell's ray start to the square's cells (as the march sees them: the face of
// the solid cells it enters), exactly that of a differential area (256 rays: 2 %).
TEST(EnclosedShare, OpenPlateSeesNothingAndAParallelSquareItsFormFactor) {
  {
    Scene scene = empty_scene();
    add_horizontal(scene, 2.5f, 13.5f, 2.5f, 13.5f, 3.3f, true, add_material(scene, glm::vec3(0.5f)));
    const GridSpec grid = make_grid({16, 16, 16}, 1.0f);
    const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
    const SurfaceCells s = find_surface_cells(scene, grid, solid);
    ASSERT_GT(s.size(), 0u);
    for (float e : enclosed_share(grid, solid, s)) ASSERT_EQ(e, 0.0f);
  }
  Scene scene = empty_scene();
  const std::uint32_t m = add_material(scene, glm::vec3(0.5f));
  add_horizontal(scene, 16.5f, 39.5f, 16.5f, 39.5f, 10.5f, true, m);   // facing up, cells 16..39 in layer 10
  add_horizontal(scene, 16.5f, 39.5f, 16.5f, 39.5f, 34.5f, false, m);  // facing down, the same cells in layer 34
  const GridSpec grid = make_grid({56, 56, 46}, 1.0f);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells s = find_surface_cells(scene, grid, solid);
  const std::vector<float> share = enclosed_share(grid, solid, s, 256);
  // Cell (27, 27, 10): its rays start at (27.5, 27.5, 11.5) and stop in the upper square's cells, x and y 16 to
  // 40, from z = 34 on.
  const auto it = std::find(s.cells.begin(), s.cells.end(), static_cast<std::int32_t>(grid.index(27, 27, 10)));
  ASSERT_NE(it, s.cells.end());
  const std::size_t c = static_cast<std::size_t>(it - s.cells.begin());
  const double h = 34.0 - 11.5;
  const double near_side = 11.5 / h, far_side = 12.5 / h;
  const double want = corner_rectangle_form_factor(near_side, near_side) +
                      2.0 * corner_rectangle_form_factor(near_side, far_side) +
                      corner_rectangle_form_factor(far_side, far_side);
  EXPECT_NEAR(share[c] / want, 1.0, 0.02) << share[c] << " against " << want;
  // Towards the square's edge less of the hemisphere is covered.
  const auto edge = std::find(s.cells.begin(), s.cells.end(), static_cast<std::int32_t>(grid.index(16, 16, 10)));
  ASSERT_NE(edge, s.cells.end());
  EXPECT_LT(share[static_cast<std::size_t>(edge - s.cells.begin())], share[c]);
}

/// A 16^3 unit grid with a large upward plate at z = 2.3.
struct PlateScene {
  Scene scene = empty_scene();
  GridSpec grid = make_grid({16, 16, 16}, 1.0f);
  std::vector<std::uint8_t> solid;
  SurfaceCells surfaces;

  explicit PlateScene(bool with_slab = false) {
    const std::uint32_t m = add_material(scene, glm::vec3(0.5f));
    add_horizontal(scene, 0.5f, 15.5f, 0.5f, 15.5f, 2.3f, true, m);
    if (with_slab) add_horizontal(scene, 2.5f, 6.5f, 3.5f, 12.5f, 8.5f, false, m);
    solid = voxelize_reference(scene, grid);
    surfaces = find_surface_cells(scene, grid, solid);
  }
  /// The plate and what `add` adds (with the plate's material); `fill`: closed geometry's inside is solid.
  PlateScene(const std::function<void(Scene&, std::uint32_t)>& add, bool fill) {
    const std::uint32_t m = add_material(scene, glm::vec3(0.5f));
    add_horizontal(scene, 0.5f, 15.5f, 0.5f, 15.5f, 2.3f, true, m);
    add(scene, m);
    solid = voxelize_reference(scene, grid);
    if (fill) fill_interior(solid, grid.dims);
    surfaces = find_surface_cells(scene, grid, solid);
  }
  /// Indices of the plate's surface cells (layer 2).
  std::vector<std::size_t> plate() const {
    std::vector<std::size_t> out;
    for (std::size_t c = 0; c < surfaces.size(); ++c) {
      if (static_cast<std::size_t>(surfaces.cells[c]) / (16 * 16) == 2) out.push_back(c);
    }
    return out;
  }
};

TEST(DirectLight, PointLightOverAPlateIsIntensityCosineOverDistanceSquared) {
  const PlateScene p;
  Light light;
  light.position = {8.0f, 7.0f, 12.0f};
  light.color = {100.0f, 50.0f, 25.0f};
  const std::vector<glm::vec3> direct = reference_direct_light(p.grid, p.solid, p.surfaces, {light});
  ASSERT_EQ(p.plate().size(), 16u * 16u);
  for (std::size_t c : p.plate()) {
    const glm::dvec3 d = glm::dvec3(light.position) - glm::dvec3(p.surfaces.position[c]);
    const double r2 = d.x * d.x + d.y * d.y + d.z * d.z;
    const double cosine = d.z / std::sqrt(r2);
    for (int ch = 0; ch < 3; ++ch) {
      const double want = light.color[ch] * cosine / r2;
      EXPECT_NEAR(direct[c][ch], want, 1e-4 * want) << "cell " << p.surfaces.cells[c];
    }
  }
}

TEST(DirectLight, SlabShadowsPartOfAPlateUnderADirectionalLight) {
  const PlateScene p(true);
  Light sun;
  sun.type = LightType::Directional;
  sun.direction = {0.0f, 0.0f, -1.0f};
  sun.color = glm::vec3(3.0f);
  const std::vector<glm::vec3> direct = reference_direct_light(p.grid, p.solid, p.surfaces, {sun});
  std::size_t shadowed = 0;
  for (std::size_t c : p.plate()) {
    const int cell = p.surfaces.cells[c];
    const int i = cell % 16, j = cell / 16 % 16;
    // Straight up from the cell's centre: the slab's cells are 2..6 by 3..12 in layer 8.
    const bool under = i >= 2 && i <= 6 && j >= 3 && j <= 12;
    shadowed += under ? 1 : 0;
    expect_near_vec3(direct[c], under ? glm::vec3(0.0f) : glm::vec3(3.0f), 1e-6, "cell " + std::to_string(cell));
  }
  EXPECT_EQ(shadowed, 5u * 10u);

  // Oblique, unshadowed: E cos.
  const PlateScene open;
  sun.direction = glm::normalize(glm::vec3(1.0f, 0.0f, -2.0f));
  const std::vector<glm::vec3> oblique = reference_direct_light(open.grid, open.solid, open.surfaces, {sun});
  for (std::size_t c : open.plate()) {
    expect_near_vec3(oblique[c], glm::vec3(3.0f * 2.0f / std::sqrt(5.0f)), 1e-5, "oblique");
  }
}

/// The vertical quad x = `x` over y in [y0, y1], z in [z0, z1], facing +x (or -x).
void add_wall(Scene& scene, float x, float y0, float y1, float z0, float z1, bool facing_plus_x,
              std::uint32_t material) {
  const glm::vec3 a(x, y0, z0), b(x, y1, z0), c(x, y1, z1), d(x, y0, z1);
  if (facing_plus_x) {
    add_quad(scene, a, b, c, d, material);
  } else {
    add_quad(scene, a, d, c, b, material);
  }
}

/// A point light's irradiance on an upward surface at p without occluders: I cos / r^2.
double unshadowed_irradiance(const Light& light, const glm::vec3& p) {
  const glm::dvec3 d = glm::dvec3(light.position) - glm::dvec3(p);
  const double r2 = glm::dot(d, d);
  return static_cast<double>(light.color.x) * d.z / std::sqrt(r2) / r2;
}

DirectLightOptions conservative_occluders() {
  DirectLightOptions options;
  options.sub_cell_occluders = false;
  return options;
}

TEST(DirectLight, RaysAlongABlocksFaceAreNotShadowedByTheFacesCells) {
  // A filled block whose +x face, x = 5.8, lies inside the cells of column 5, and a point light at x = 5.95 beside
  // it (in one of those cells): the rays from the floor beyond the face run in front of it, through its cells.
  const PlateScene p([](Scene& s, std::uint32_t m) { add_box(s, {2.2f, 3.2f, 2.3f}, {5.8f, 12.7f, 13.4f}, m); }, true);
  Light light;
  light.position = {5.95f, 8.0f, 12.5f};
  light.color = glm::vec3(100.0f);
  const std::vector<glm::vec3> direct = reference_direct_light(p.grid, p.solid, p.surfaces, {light});
  const std::vector<glm::vec3> conservative =
      reference_direct_light(p.grid, p.solid, p.surfaces, {light}, conservative_occluders());
  int checked = 0, dark_conservative = 0;
  for (std::size_t c : p.plate()) {
    if (p.surfaces.cells[c] % 16 < 6) continue;  // the floor beyond the block's face cells
    const double want = unshadowed_irradiance(light, p.surfaces.position[c]);
    EXPECT_NEAR(direct[c].x, want, 1e-4 * want) << "cell " << p.surfaces.cells[c];
    dark_conservative += conservative[c].x == 0.0f ? 1 : 0;
    ++checked;
  }
  EXPECT_EQ(checked, 10 * 16);
  // Every solid cell blocking, the face's cells shadow the floor next to the block.
  EXPECT_GT(dark_conservative, 16);
  std::cout << "floor beside the block: " << checked << " cells lit; " << dark_conservative
            << " dark with every solid cell blocking\n";
}

TEST(DirectLight, WallsACellThickOrThinnerBlockEveryRayThroughThem) {
  // Walls across the whole grid between the floor's x < 7 and lights at x >= 10, in several ways a cell holds
  // them; point lights at many positions (some on cell edges and corners) and oblique suns.
  const float lo = -0.5f, hi = 16.5f;  // beyond the grid
  const std::vector<std::pair<std::string, std::function<void(Scene&, std::uint32_t)>>> walls = {
      {"quad facing the lights", [&](Scene& s, std::uint32_t m) { add_wall(s, 8.3f, lo, hi, 2.3f, hi, true, m); }},
      {"quad facing the floor", [&](Scene& s, std::uint32_t m) { add_wall(s, 8.3f, lo, hi, 2.3f, hi, false, m); }},
      {"quad in a cell face", [&](Scene& s, std::uint32_t m) { add_wall(s, 8.0f, lo, hi, 2.3f, hi, true, m); }},
      {"double-sided quad",
       [&](Scene& s, std::uint32_t) {
         add_wall(s, 8.5f, lo, hi, 2.3f, hi, true, add_material(s, glm::vec3(0.5f), {}, true));
       }},
      {"box 0.4 thick",
       [&](Scene& s, std::uint32_t m) {
         add_box(s, {8.2f, lo, 2.3f}, {8.6f, hi, hi}, m);
       }},
      {"tilted quad",
       [&](Scene& s, std::uint32_t m) {
         add_quad(s, {7.6f, lo, 2.3f}, {7.6f, hi, 2.3f}, {9.4f, hi, hi}, {9.4f, lo, hi}, m);
       }},
  };
  std::vector<Light> lights;
  for (float x : {10.0f, 11.0f, 14.5f}) {
    for (float y : {0.5f, 4.0f, 8.0f, 13.2f, 15.5f}) {
      for (float z : {3.6f, 6.0f, 10.5f, 15.2f}) {
        Light l;
        l.position = {x, y, z};
        l.color = glm::vec3(50.0f);
        lights.push_back(l);
      }
    }
  }
  for (float slope : {0.25f, 0.5f, 1.0f, 1.2f}) {
    Light sun;
    sun.type = LightType::Directional;
    sun.direction = -glm::normalize(glm::vec3(1.0f, 0.0f, slope));
    sun.color = glm::vec3(2.0f);
    lights.push_back(sun);
  }
  for (const auto& [name, add] : walls) {
    SCOPED_TRACE(name);
    const PlateScene p(add, true);
    for (const DirectLightOptions& options : {DirectLightOptions{}, conservative_occluders()}) {
      const std::vector<glm::vec3> direct = reference_direct_light(p.grid, p.solid, p.surfaces, lights, options);
      int behind = 0, lit_beyond = 0;
      for (std::size_t c : p.plate()) {
        const int i = p.surfaces.cells[c] % 16;
        if (i <= 6) {
          ++behind;
          EXPECT_EQ(direct[c], glm::vec3(0.0f)) << "cell " << p.surfaces.cells[c];
        }
        lit_beyond += i >= 10 && direct[c].x > 0.0f ? 1 : 0;
      }
      EXPECT_EQ(behind, 7 * 16);
      EXPECT_GT(lit_beyond, 0);
    }
  }
}

TEST(DirectLight, SlabShadowUnderAnObliqueSunIsWithinACellRowOfItsGeometricShadow) {
  // A 4 x 9 slab 6.3 above the floor, facing down. Every solid cell blocking, its shadow grows by the slab cells'
  // depth along the rays; through its plane, only by the cells' lateral extent beyond the slab's edges.
  const PlateScene p([](Scene& s, std::uint32_t m) { add_horizontal(s, 2.2f, 6.2f, 3.3f, 12.3f, 8.6f, false, m); },
                     false);
  const double geometric = 4.0 * 9.0;  // the slab's area: horizontal slab, horizontal floor
  const double one_row = 2.0 * (4.0 + 9.0);
  for (const glm::vec3& towards_sun : {glm::vec3(-1.0f, 0.0f, 1.0f), glm::vec3(-0.5f, 0.4f, 1.0f)}) {
    Light sun;
    sun.type = LightType::Directional;
    sun.direction = -glm::normalize(towards_sun);
    sun.color = glm::vec3(3.0f);
    const auto shadowed_area = [&](const DirectLightOptions& options) {
      const std::vector<glm::vec3> direct = reference_direct_light(p.grid, p.solid, p.surfaces, {sun}, options);
      double area = 0.0;
      for (std::size_t c : p.plate()) area += direct[c] == glm::vec3(0.0f) ? p.surfaces.area[c] : 0.0f;
      return area;
    };
    const double sub_cell = shadowed_area({});
    const double conservative = shadowed_area(conservative_occluders());
    EXPECT_NEAR(sub_cell, geometric, one_row);
    EXPECT_LT(sub_cell, conservative);
    std::cout << "slab's shadow towards (" << towards_sun.x << ", " << towards_sun.y << ", " << towards_sun.z
              << "): " << sub_cell << " through its plane, " << conservative << " every solid cell blocking, "
              << geometric << " geometric\n";
  }
}

TEST(DirectLight, SpotLightIsFullInsideItsInnerConeAndDarkOutsideItsOuterCone) {
  const PlateScene p;
  Light spot;
  spot.type = LightType::Spot;
  spot.position = {8.0f, 8.0f, 12.0f};
  spot.direction = {0.0f, 0.0f, -1.0f};
  spot.color = glm::vec3(200.0f);
  spot.inner_cone = 0.25f;
  spot.outer_cone = 0.5f;
  const std::vector<glm::vec3> direct = reference_direct_light(p.grid, p.solid, p.surfaces, {spot});
  int inside = 0, between = 0, outside = 0;
  for (std::size_t c : p.plate()) {
    const glm::dvec3 d = glm::dvec3(spot.position) - glm::dvec3(p.surfaces.position[c]);
    const double r2 = glm::dot(d, d);
    const double cosine = d.z / std::sqrt(r2);  // also the cosine to the spot's axis
    const double angle = std::acos(cosine);
    const double full = 200.0 * cosine / r2;
    if (angle < spot.inner_cone - 1e-3) {
      ++inside;
      EXPECT_NEAR(direct[c].x, full, 1e-4 * full);
    } else if (angle > spot.outer_cone + 1e-3) {
      ++outside;
      EXPECT_EQ(direct[c].x, 0.0f);
    } else if (angle > spot.inner_cone + 1e-3 && angle < spot.outer_cone - 1e-3) {
      ++between;
      const double t = (cosine - std::cos(0.5)) / (std::cos(0.25) - std::cos(0.5));
      EXPECT_NEAR(direct[c].x, full * t * t, 1e-4 * full);
      EXPECT_LT(direct[c].x, full);
      EXPECT_GT(direct[c].x, 0.0f);
    }
  }
  EXPECT_GT(inside, 0);
  EXPECT_GT(between, 0);
  EXPECT_GT(outside, 0);
}

/// Irradiance / radiance at a point facing a parallel Lambertian rectangle [x0, x1] x [y0, y1] (relative to the
/// point's foot) at height h: pi times the form factor, the corner formula summed with signs.
double rectangle_irradiance(double x0, double x1, double y0, double y1, double h) {
  const auto corner = [h](double x, double y) {
    const double sx = x < 0 ? -1.0 : 1.0, sy = y < 0 ? -1.0 : 1.0;
    const double a = std::fabs(x) / h, b = std::fabs(y) / h;
    const double f = (a / std::sqrt(1 + a * a) * std::atan(b / std::sqrt(1 + a * a)) +
                      b / std::sqrt(1 + b * b) * std::atan(a / std::sqrt(1 + b * b))) /
                     (2.0 * kPi);
    return sx * sy * f;
  };
  return kPi * (corner(x1, y1) - corner(x0, y1) - corner(x1, y0) + corner(x0, y0));
}

TEST(DirectLight, EmissivePanelGivesTheIrradianceOfItsFormFactor) {
  // A 2 x 2 panel of radiance L, facing down, 6 above a plate; cells of 0.25, so emitter pieces of at most 0.5.
  Scene scene = empty_scene();
  add_horizontal(scene, 1.0f, 9.0f, 1.0f, 9.0f, 1.3f, true, add_material(scene, glm::vec3(0.5f)));
  const glm::vec3 radiance(4.0f, 2.0f, 1.0f);
  add_horizontal(scene, 4.0f, 6.0f, 4.0f, 6.0f, 7.3f, false, add_material(scene, glm::vec3(0.8f), radiance));
  const GridSpec grid = make_grid({40, 40, 40}, 0.25f);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells s = find_surface_cells(scene, grid, solid);
  const std::vector<Light> lights = direct_lights(scene, grid);
  ASSERT_GT(lights.size(), 8u);
  for (const Light& l : lights) EXPECT_EQ(l.type, LightType::Emitter);
  const std::vector<glm::vec3> direct = reference_direct_light(grid, solid, s, lights);
  int checked = 0;
  double worst = 0.0;
  for (std::size_t c = 0; c < s.size(); ++c) {
    const glm::vec3& p = s.position[c];
    if (std::fabs(p.z - 1.3f) > 1e-3f || std::fabs(p.x - 5.0f) > 3.0f || std::fabs(p.y - 5.0f) > 3.0f) continue;
    const double h = 7.3 - static_cast<double>(p.z);
    const double e = rectangle_irradiance(4.0 - p.x, 6.0 - p.x, 4.0 - p.y, 6.0 - p.y, h);
    for (int ch = 0; ch < 3; ++ch) {
      const double want = radiance[ch] * e;
      worst = std::max(worst, std::fabs(direct[c][ch] - want) / want);
      EXPECT_NEAR(direct[c][ch], want, 0.02 * want) << "at " << p.x << ", " << p.y;
    }
    ++checked;
  }
  EXPECT_GT(checked, 500);
  std::cout << "emitter pieces against the exact irradiance: " << checked << " cells, worst " << worst << "\n";
}

TEST(DirectLight, DirectLightsAreTheSceneLightsThenItsEmitters) {
  const Scene scene = builtin_scene("cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 64, 1);
  const std::vector<Light> lights = direct_lights(scene, grid);
  const float diagonal = glm::length(scene.bounds().extent());
  const std::vector<Light> emitters = emitter_lights(scene, std::max(2.0f * grid.cell_size, diagonal / 32.0f));
  ASSERT_EQ(lights.size(), scene.lights.size() + emitters.size());
  ASSERT_FALSE(emitters.empty());
  EXPECT_EQ(lights.back().position, emitters.back().position);
}

/// A point, a spot and a directional light inside the Cornell box, and then `extra` random point lights, so that
/// the device's chunks of lights are more than one.
std::vector<Light> punctual_lights(int extra) {
  std::vector<Light> lights(3);
  lights[0].position = {278.0f, 500.0f, 279.5f};
  lights[0].color = {5e4f, 4e4f, 3e4f};
  lights[1].type = LightType::Spot;
  lights[1].position = {150.0f, 450.0f, 200.0f};
  lights[1].direction = glm::normalize(glm::vec3(0.3f, -1.0f, 0.2f));
  lights[1].inner_cone = 0.3f;
  lights[1].outer_cone = 0.6f;
  lights[1].range = 900.0f;
  lights[1].color = glm::vec3(8e4f);
  lights[2].type = LightType::Directional;
  lights[2].direction = glm::normalize(glm::vec3(0.2f, -0.3f, 1.0f));  // in through the open side
  lights[2].color = {2.0f, 2.0f, 1.5f};
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(20.0f, 530.0f);
  for (int n = 0; n < extra; ++n) {
    Light l;
    l.position = {u(rng), u(rng), u(rng)};
    l.color = glm::vec3(1e3f);
    lights.push_back(l);
  }
  return lights;
}

IRVOL_DEVICE_TEST_SUITE(DirectLightOnDevice);

TEST_P(DirectLightOnDevice, MatchesReferenceOnTheCornellBox) {
  Device& device = device_under_test();
  const Scene scene = builtin_scene("cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 64, 1);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  const SurfaceCells surfaces = find_surface_cells(scene, grid, solid);
  ASSERT_GT(surfaces.size(), 10000u);
  DirectLight on_device(device, grid, solid, surfaces);
  std::vector<Light> mixed = punctual_lights(240);
  const std::vector<Light> emitters = direct_lights(scene, grid);
  mixed.insert(mixed.end(), emitters.begin(), emitters.end());
  // More than one chunk of lights (direct_light_impl.hpp's lights_per_chunk: 306 at 64^3).
  ASSERT_GT(mixed.size(), static_cast<std::size_t>(60000 / (grid.dims.x + grid.dims.y + grid.dims.z + 4)));
  for (const auto& [name, lights] : {std::pair{std::string("direct_lights"), emitters},
                                     std::pair{std::string("point, spot, directional, emitters"), mixed}}) {
    SCOPED_TRACE(name);
    // The reference is the same for every device: computed once per light set.
    static std::map<std::string, std::vector<glm::vec3>> references;
    if (references.count(name) == 0) references[name] = reference_direct_light(grid, solid, surfaces, lights);
    const std::vector<glm::vec3>& want = references[name];
    const std::vector<glm::vec3> got = on_device.compute(lights);
    ASSERT_EQ(got.size(), want.size());
    float largest = 0.0f;
    for (const glm::vec3& w : want) largest = std::max({largest, w.x, w.y, w.z});
    ASSERT_GT(largest, 0.0f);
    std::size_t identical = 0, lit = 0, visibility_differs = 0;
    double worst = 0.0;
    for (std::size_t c = 0; c < want.size(); ++c) {
      identical += got[c] == want[c] ? 1 : 0;
      lit += want[c] != glm::vec3(0.0f) ? 1 : 0;
      visibility_differs += (got[c] == glm::vec3(0.0f)) != (want[c] == glm::vec3(0.0f)) ? 1 : 0;
      worst = std::max(worst, relative_difference(got[c], want[c], 1e-6 * largest));
    }
    EXPECT_EQ(visibility_differs, 0u);
    EXPECT_LE(worst, 1e-5);
    EXPECT_GT(lit, want.size() / 4);
    std::cout << name << ": " << lights.size() << " lights, " << want.size() << " surface cells, " << identical
              << " identical to the reference, worst relative difference " << worst << "\n";
  }
  EXPECT_EQ(on_device.compute({}), std::vector<glm::vec3>(surfaces.size(), glm::vec3(0.0f)));
}

TEST_P(DirectLightOnDevice, MatchesReferenceWithRaysAlongCellEdges) {
  // Lights and surfaces on cell corners and edges of a unit grid: the march's ties decide, by the same floats.
  Device& device = device_under_test();
  const PlateScene p(true);
  std::vector<Light> lights;
  for (int n = 0; n < 40; ++n) {
    Light l;
    l.position = {static_cast<float>(2 + n % 12), static_cast<float>(3 + n / 12), 13.0f};
    l.color = glm::vec3(50.0f);
    lights.push_back(l);
  }
  Light sun;
  sun.type = LightType::Directional;
  sun.direction = glm::normalize(glm::vec3(1.0f, 1.0f, -1.0f));
  lights.push_back(sun);
  DirectLight on_device(device, p.grid, p.solid, p.surfaces);
  const std::vector<glm::vec3> want = reference_direct_light(p.grid, p.solid, p.surfaces, lights);
  const std::vector<glm::vec3> got = on_device.compute(lights);
  ASSERT_EQ(got.size(), want.size());
  for (std::size_t c = 0; c < want.size(); ++c) {
    EXPECT_LE(relative_difference(got[c], want[c], 1e-6), 1e-5) << "cell " << p.surfaces.cells[c];
  }
}

TEST_P(DirectLightOnDevice, MatchesReferenceThroughSurfaceCellsPlanes) {
  // Rays through surface cells, crossing their planes or passing in front of them: a block's face beside a light,
  // a tilted wall, an oblique slab; both visibility rules.
  Device& device = device_under_test();
  const std::vector<PlateScene> scenes = {
      PlateScene(
          [](Scene& s, std::uint32_t m) {
            add_box(s, {2.2f, 3.2f, 2.3f}, {5.8f, 12.7f, 13.4f}, m);
          },
          true),
      PlateScene(
          [](Scene& s, std::uint32_t m) {
            add_quad(s, {7.6f, -1.0f, 2.3f}, {7.6f, 17.0f, 2.3f}, {9.4f, 17.0f, 16.5f}, {9.4f, -1.0f, 16.5f}, m);
          },
          false),
      PlateScene([](Scene& s, std::uint32_t m) { add_horizontal(s, 2.2f, 6.2f, 3.3f, 12.3f, 8.6f, false, m); }, false),
  };
  std::vector<Light> lights;
  for (int n = 0; n < 30; ++n) {
    Light l;
    l.position = {5.95f + 0.3f * static_cast<float>(n % 6), 1.0f + 2.5f * static_cast<float>(n / 6), 12.5f};
    l.color = glm::vec3(50.0f);
    lights.push_back(l);
  }
  for (const glm::vec3& towards : {glm::vec3(-1.0f, 0.0f, 1.0f), glm::vec3(1.0f, 0.3f, 0.7f)}) {
    Light sun;
    sun.type = LightType::Directional;
    sun.direction = -glm::normalize(towards);
    sun.color = glm::vec3(2.0f);
    lights.push_back(sun);
  }
  for (std::size_t n = 0; n < scenes.size(); ++n) {
    const PlateScene& p = scenes[n];
    for (const DirectLightOptions& options : {DirectLightOptions{}, conservative_occluders()}) {
      SCOPED_TRACE("scene " + std::to_string(n) + (options.sub_cell_occluders ? ", sub-cell" : ", conservative"));
      DirectLight on_device(device, p.grid, p.solid, p.surfaces, options);
      const std::vector<glm::vec3> want = reference_direct_light(p.grid, p.solid, p.surfaces, lights, options);
      const std::vector<glm::vec3> got = on_device.compute(lights);
      ASSERT_EQ(got.size(), want.size());
      for (std::size_t c = 0; c < want.size(); ++c) {
        EXPECT_EQ(got[c] == glm::vec3(0.0f), want[c] == glm::vec3(0.0f)) << "cell " << p.surfaces.cells[c];
        EXPECT_LE(relative_difference(got[c], want[c], 1e-6), 1e-5) << "cell " << p.surfaces.cells[c];
      }
    }
  }
}

}  // namespace
}  // namespace irvol
