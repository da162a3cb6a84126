// The renderer, headless through EGL: `irvol render` against a golden image, colour bleeding where it should
// be, a scene without light black but for the ambient term, the direct term of every kind of light against
// incident_light() (a spot's cone, a directional light's shadow, an emissive panel and its emitter proxies), and
// the host-copy path uploading exactly what the kernel wrote.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <stdexcept>

#include <tinyexr.h>
#include <glm/glm.hpp>

#include "camera.hpp"
#include "headless_context.hpp"
#include "image_compare.hpp"
#include "irvol/compare.hpp"
#include "irvol/gather.hpp"
#include "irvol/io.hpp"
#include "irvol/radiosity.hpp"
#include "irvol/reference.hpp"
#include "irvol/voxelize.hpp"
#include "renderer.hpp"
#include "test_scenes.hpp"
#include "test_support.hpp"
#include "volume_upload.hpp"

namespace irvol {
namespace {

namespace fs = std::filesystem;

/// The renderer's radiance of a Lambertian surface is its albedo over pi times its irradiance.
constexpr float kInvPi = 0.318309886f;

/// Why no headless OpenGL context can be made here ("" when one can).
const std::string& no_gl_reason() {
  static const std::string reason = [] {
    try {
      viewer::HeadlessContext context;
      viewer::Renderer renderer;
      return std::string();
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
  }();
  return reason;
}

#define IRVOL_REQUIRE_GL_AND_CL()                                                                    \
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason(); \
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason()

// The golden image's render: small, so the suite stays quick on two cores, and converged, so that the power
// balance runs as in the quick start. To regenerate it after a deliberate change of the picture:
// IRVOL_UPDATE_GOLDEN=1 render_test --gtest_filter=Render.CornellBoxMatchesGoldenImage (then look at it).
const std::string kCornellArguments =
    "builtin:cornell --volume diffusion --resolution 32 --converge 1e-4 --updates 3000 --width 256 --height 256";
const fs::path kGolden = fs::path(IRVOL_SOURCE_DIR) / "tests/golden/cornell_256.png";

/// Pixel position of a world point in a `width` x `height` image of `camera` (row 0 at the top).
glm::ivec2 project(const viewer::Camera& camera, const glm::vec3& world, int width, int height) {
  const glm::vec4 clip = camera.view_projection(float(width) / float(height)) * glm::vec4(world, 1.0f);
  const glm::vec2 ndc = glm::vec2(clip) / clip.w;
  return {int((ndc.x * 0.5f + 0.5f) * float(width)), int((0.5f - ndc.y * 0.5f) * float(height))};
}

/// Mean RGB of a (2r+1)^2 window, clipped to the image.
glm::dvec3 window_mean(const Image& image, glm::ivec2 centre, int r) {
  glm::dvec3 sum(0.0);
  int n = 0;
  for (int y = std::max(0, centre.y - r); y <= std::min(image.height - 1, centre.y + r); ++y) {
    for (int x = std::max(0, centre.x - r); x <= std::min(image.width - 1, centre.x + r); ++x) {
      const std::size_t p = (std::size_t(y) * std::size_t(image.width) + std::size_t(x)) * 3;
      sum += glm::dvec3(image.rgb[p], image.rgb[p + 1], image.rgb[p + 2]);
      ++n;
    }
  }
  return n > 0 ? sum / double(n) : sum;
}

/// Holds `actual` to the golden image at `golden` (IRVOL_UPDATE_GOLDEN=1 writes it instead and skips). llvmpipe
/// versions and vector widths differ in the last bits of rasterization and filtering: a thin band of differing
/// edge pixels and a small mean are allowed, nothing like a changed image. On failure the difference and the
/// expected image go to `dir` as STEM_diff.png and STEM_expected.png.
void expect_matches_golden(const Image& actual, const fs::path& golden_path, const fs::path& dir,
                           const std::string& stem) {
  if (std::getenv("IRVOL_UPDATE_GOLDEN") != nullptr) {
    write_file_atomic(golden_path, png_bytes(actual));
    GTEST_SKIP() << "IRVOL_UPDATE_GOLDEN: wrote " << golden_path;
  }
  const Image golden = test::read_png(golden_path);
  ASSERT_GT(golden.width, 0) << "missing golden image " << golden_path;
  const test::ImageDifference d = test::compare_images(actual, golden, 24);
  ASSERT_TRUE(d.same_size) << actual.width << "x" << actual.height << " vs golden " << golden.width << "x"
                           << golden.height;
  const bool pass = d.mean_abs <= 1.5 && d.fraction_over <= 0.005;
  if (!pass) {
    write_file_atomic(dir / (stem + "_diff.png"), png_bytes(d.diff));
    write_file_atomic(dir / (stem + "_expected.png"), png_bytes(golden));
  }
  EXPECT_TRUE(pass) << "mean |difference| " << d.mean_abs << " (bound 1.5), pixels over 24: " << d.fraction_over * 100
                    << "% (bound 0.5%), largest " << d.max_abs << "; difference " << dir / (stem + "_diff.png");
}

TEST(Render, CornellBoxMatchesGoldenImage) {
  IRVOL_REQUIRE_GL_AND_CL();
  const fs::path dir = test::output_dir("golden");
  const fs::path actual_path = dir / "cornell_actual.png";
  const fs::path exr_path = dir / "cornell.exr";
  fs::remove(actual_path);
  const test::CommandResult r = test::run_command(std::string(IRVOL_EXE) + " render " + kCornellArguments + " --out " +
                                                  actual_path.string() + " --hdr " + exr_path.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("cell updates/s"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("rendered 256x256"), std::string::npos) << r.output;
  const Image actual = test::read_png(actual_path);
  ASSERT_EQ(actual.width, 256) << "unreadable " << actual_path;

  expect_matches_golden(actual, kGolden, dir, "cornell");
  if (IsSkipped()) return;

  // The EXR is linear radiance of the same size, finite and not all dark.
  float* rgba = nullptr;
  int width = 0, height = 0;
  const char* error = nullptr;
  ASSERT_EQ(LoadEXR(&rgba, &width, &height, exr_path.c_str(), &error), TINYEXR_SUCCESS) << (error ? error : "");
  EXPECT_EQ(width, 256);
  EXPECT_EQ(height, 256);
  float brightest = 0.0f;
  bool finite = true;
  for (int p = 0; p < width * height * 4; ++p) {
    finite = finite && std::isfinite(rgba[p]);
    if (p % 4 != 3) brightest = std::max(brightest, rgba[p]);
  }
  std::free(rgba);
  EXPECT_TRUE(finite);
  EXPECT_GT(brightest, 0.1f);
}

// The default volume's picture (the gather, settled to its default 1e-4, as the quick start renders it) against
// its own golden image. To regenerate it after a deliberate change of the picture:
// IRVOL_UPDATE_GOLDEN=1 render_test --gtest_filter=Render.GatherVolumeMatchesItsGoldenImage (then look at it).
TEST(Render, GatherVolumeMatchesItsGoldenImage) {
  IRVOL_REQUIRE_GL_AND_CL();
  const fs::path golden_path = fs::path(IRVOL_SOURCE_DIR) / "tests/golden/cornell_gather_256.png";
  const fs::path dir = test::output_dir("golden");
  const fs::path actual_path = dir / "cornell_gather_actual.png";
  fs::remove(actual_path);
  const test::CommandResult r = test::run_command(
      std::string(IRVOL_EXE) + " render builtin:cornell --resolution 32 --width 256 --height 256 --out " +
      actual_path.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("gather volume"), std::string::npos) << "the default volume is the gather:\n" << r.output;
  EXPECT_NE(r.output.find(", settled at change"), std::string::npos) << r.output;
  const Image actual = test::read_png(actual_path);
  ASSERT_EQ(actual.width, 256) << "unreadable " << actual_path;
  expect_matches_golden(actual, golden_path, dir, "cornell_gather");
}

TEST(Render, RedWallNeighbourhoodIsRedderThanTheGreenWalls) {
  IRVOL_REQUIRE_GL_AND_CL();
  const fs::path out = test::output_dir("bleed") / "cornell.png";
  const test::CommandResult r =
      test::run_command(std::string(IRVOL_EXE) + " render " + kCornellArguments + " --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Image image = test::read_png(out);
  ASSERT_EQ(image.width, 256);
  const viewer::Camera camera = viewer::default_camera(builtin_scene("cornell"));
  // The walls' centres (red at x = 552.8..556, green at x = 0) and the floor and back wall beside them.
  const glm::dvec3 red = window_mean(image, project(camera, {540.0f, 274.0f, 300.0f}, 256, 256), 12);
  const glm::dvec3 green = window_mean(image, project(camera, {15.0f, 274.0f, 300.0f}, 256, 256), 12);
  const auto redness = [](const glm::dvec3& c) { return c.x / (c.x + c.y + c.z + 1e-9); };
  const auto greenness = [](const glm::dvec3& c) { return c.y / (c.x + c.y + c.z + 1e-9); };
  EXPECT_GT(redness(red), redness(green) + 0.15) << "red side " << red.x << "," << red.y << "," << red.z
                                                 << "; green side " << green.x << "," << green.y << "," << green.z;
  EXPECT_GT(greenness(green), greenness(red) + 0.15);
}

/// A scene with its light removed (punctual lights and emission), rendered through the whole path (simulation,
/// host copy, renderer): every pixel is the background or the ambient term times one of the materials' colours,
/// tone-mapped.
TEST(Render, SceneWithoutLightIsBlackButAmbient) {
  IRVOL_REQUIRE_GL_AND_CL();
  Scene scene = builtin_scene("cornell");
  scene.lights.clear();
  for (Material& m : scene.materials) m.emission = glm::vec3(0.0f);
  const GridSpec grid = fit_grid(scene.bounds(), 24);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  Simulation simulation(test::all_devices().front(), grid, solid, SimulationParams{});
  simulation.set_lights(scene.lights);
  simulation.reset();
  simulation.step(50);

  viewer::HeadlessContext context;
  viewer::Renderer renderer;
  renderer.set_scene(scene, grid, solid);
  renderer.set_lights(scene.lights);
  viewer::HostCopyUpload().upload(simulation, renderer);
  viewer::RenderSettings settings;
  renderer.render(viewer::default_camera(scene), settings, 96, 96);
  const Image image = renderer.read_image();

  // The tone map and encoding of tonemap.frag, on the host.
  const auto display = [&](float linear) {
    const float x = linear * settings.exposure;
    const float mapped = std::clamp((x * (2.51f * x + 0.03f)) / (x * (2.43f * x + 0.59f) + 0.14f), 0.0f, 1.0f);
    const float encoded = mapped <= 0.0031308f ? mapped * 12.92f : 1.055f * std::pow(mapped, 1.0f / 2.4f) - 0.055f;
    return encoded * 255.0f;
  };
  std::vector<glm::vec3> expected = {glm::vec3(0.0f)};
  for (const Material& m : scene.materials) {
    // Radiance: albedo over pi times the irradiance.
    const glm::vec3 radiance = settings.ambient * m.base_color * kInvPi;
    expected.push_back({display(radiance.x), display(radiance.y), display(radiance.z)});
  }
  std::size_t lit = 0, unexplained = 0;
  for (std::size_t p = 0; p < image.rgb.size() / 3; ++p) {
    const glm::vec3 c(image.rgb[3 * p], image.rgb[3 * p + 1], image.rgb[3 * p + 2]);
    bool explained = false;
    for (const glm::vec3& e : expected) {
      const glm::vec3 d = glm::abs(c - e);
      explained = explained || std::max({d.x, d.y, d.z}) <= 2.0f;
    }
    unexplained += explained ? 0 : 1;
    lit += (c.x + c.y + c.z > 0.0f) ? 1 : 0;
  }
  EXPECT_EQ(unexplained, 0u) << "pixels that are neither background nor ambient";
  EXPECT_GT(lit, image.rgb.size() / 3 / 4) << "the ambient term should show the box";
}

/// The GLSL lookup tests' set-up: a white quad at z = 0.43 across the unit cube, a 12-cell grid over the cube, a
/// camera in front of the quad, and the world points (with the camera-facing normal, as the shader picks it) where
/// the rays of the pixels meet the quad away from its edge.
struct LookupQuad {
  static constexpr float kZ = 0.43f;
  static constexpr int kSize = 96;
  Scene scene;
  GridSpec grid;
  viewer::Camera camera;
  std::vector<glm::vec3> points, normals;
  std::vector<std::size_t> pixels;  ///< y * kSize + x, more than half of the image's

  /// The volume's light only: no direct light, no ambient.
  static viewer::RenderSettings volume_only() {
    viewer::RenderSettings settings;
    settings.lighting = viewer::LightingMode::Volume;
    settings.shadows = false;
    settings.ambient = 0.0f;
    return settings;
  }

  LookupQuad() {
    const float z = kZ;
    scene.name = "lookup quad";
    scene.materials.push_back({"white", glm::vec3(1.0f)});
    scene.positions = {{0.02f, 0.03f, z}, {0.97f, 0.03f, z}, {0.97f, 0.98f, z}, {0.02f, 0.98f, z}};
    scene.indices = {0, 1, 2, 0, 2, 3};
    scene.triangle_material = {0, 0};
    Bounds bounds;
    bounds.add(glm::vec3(0.0f));
    bounds.add(glm::vec3(1.0f));
    grid = fit_grid(bounds, 12);
    camera.eye = {0.5f, 0.5f, -1.5f};
    camera.target = {0.5f, 0.5f, z};
    camera.fov_y_degrees = 30.0f;
    camera.near_plane = 0.1f;
    camera.far_plane = 10.0f;
    const int size = kSize;
    const glm::mat4 inverse = glm::inverse(camera.view_projection(1.0f));
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        const glm::vec2 ndc((float(x) + 0.5f) / float(size) * 2.0f - 1.0f,
                            1.0f - (float(y) + 0.5f) / float(size) * 2.0f);
        glm::vec4 near_point = inverse * glm::vec4(ndc, -1.0f, 1.0f), far_point = inverse * glm::vec4(ndc, 1.0f, 1.0f);
        const glm::vec3 a = glm::vec3(near_point) / near_point.w, b = glm::vec3(far_point) / far_point.w;
        const glm::vec3 p = a + (b - a) * ((z - a.z) / (b.z - a.z));
        if (p.x < 0.03f || p.x > 0.96f || p.y < 0.04f || p.y > 0.97f) continue;  // off the quad or at its edge
        points.push_back(p);
        normals.push_back({0.0f, 0.0f, -1.0f});
        pixels.push_back(std::size_t(y) * std::size_t(size) + std::size_t(x));
      }
    }
    if (pixels.size() <= std::size_t(size * size / 2)) throw std::logic_error("the lookup quad fills too few pixels");
  }
};

/// How many of `pixels` differ from `expected` by more than `tolerance` in some channel; `worst` the largest such
/// difference.
std::size_t pixels_off(const viewer::HdrImage& hdr, const std::vector<std::size_t>& pixels,
                       const std::vector<glm::vec3>& expected, double tolerance, double& worst) {
  std::size_t off = 0;
  for (std::size_t i = 0; i < pixels.size(); ++i) {
    for (int ch = 0; ch < 3; ++ch) {
      const double d = std::fabs(double(hdr.rgb[3 * pixels[i] + std::size_t(ch)]) - double(expected[i][ch]));
      if (d > tolerance) {
        ++off;
        worst = std::max(worst, d);
        break;
      }
    }
  }
  return off;
}

/// The GLSL lookup of scene.frag against reference_lookup (the definition kernels/lookup.cl implements),
/// plain and normal-aware: a white quad across a grid of random light (half-rounded, as the texture stores
/// it) and random solid cells, rendered volume-only without ambient light, read back as linear HDR, and each
/// pixel compared with the reference at the world point its ray meets the quad. Tolerance: 4e-3 of the largest
/// value (the HDR target is half-float), for all but a few pixels where the normal-aware lookup switches
/// corners, at a cell-centre plane, between the rasterizer's point and the host's.
TEST(Render, GlslLookupEqualsTheReferenceLookup) {
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason();
  const LookupQuad q;
  const Scene& scene = q.scene;
  const GridSpec& grid = q.grid;
  const std::size_t cells = grid.cell_count();
  std::vector<std::uint8_t> solid(cells, 0);
  std::vector<float> light(cells * 3, 0.0f);
  std::uint32_t state = 12345u;
  auto next = [&state] {
    state = state * 1664525u + 1013904223u;
    return float(state >> 8) / float(1u << 24);
  };
  for (std::size_t c = 0; c < cells; ++c) {
    solid[c] = next() < 0.25f ? 1 : 0;
    const bool unlit = next() < 0.15f;
    for (int ch = 0; ch < 3; ++ch) light[3 * c + ch] = unlit ? 0.0f : round_to_half(0.1f + 2.0f * next());
  }
  std::vector<glm::vec3> light_cells(cells);
  float largest = 0.0f;
  for (std::size_t c = 0; c < cells; ++c) {
    light_cells[c] = {light[3 * c], light[3 * c + 1], light[3 * c + 2]};
    largest = std::max({largest, light_cells[c].x, light_cells[c].y, light_cells[c].z});
  }

  viewer::HeadlessContext context;
  viewer::Renderer renderer;
  renderer.set_scene(scene, grid, solid);
  renderer.set_lights({});
  renderer.upload_light(light);
  const viewer::Camera& camera = q.camera;
  const int size = LookupQuad::kSize;
  const std::vector<std::uint8_t> flags = cell_flags(grid.dims, solid, 6);

  for (const bool normal_aware : {false, true}) {
    viewer::RenderSettings settings = LookupQuad::volume_only();
    settings.normal_aware = normal_aware;
    renderer.render(camera, settings, size, size);
    const viewer::HdrImage hdr = renderer.read_hdr();
    ASSERT_EQ(hdr.width, size);
    const std::vector<glm::vec3>& points = q.points;
    const std::vector<glm::vec3>& normals = q.normals;
    const std::vector<std::size_t>& pixels = q.pixels;
    std::vector<glm::vec3> grid_points, grid_normals;
    world_to_grid_samples(grid, points, normals, grid_points, grid_normals);
    LookupOptions options;
    options.normal_aware = normal_aware;
    options.normal_offset_cells = settings.normal_offset_cells;
    std::vector<glm::vec3> expected =
        reference_lookup(grid.dims, flags, light_cells, grid_points, grid_normals, options);
    for (glm::vec3& e : expected) e *= kInvPi;  // a white surface's radiance
    double worst = 0.0;
    const std::size_t off = pixels_off(hdr, pixels, expected, 4e-3 * kInvPi * largest, worst);
    EXPECT_LE(off, pixels.size() / 200) << (normal_aware ? "normal-aware" : "plain") << ": " << off << " of "
                                        << pixels.size() << " pixels differ, by up to " << worst;
    if (!normal_aware) {
      EXPECT_EQ(off, 0u) << "the plain lookup is continuous: no pixel should differ";
    }
  }
}

/// The GLSL gather lookup of scene.frag against reference_gather_lookup (the definition
/// kernels/gather.cl implements): a white quad across a grid of random coefficients (half-rounded, as the
/// textures store them) and random solid cells holding random surface records, rendered volume-only without ambient
/// light, each pixel compared with the reference at the world point its ray meets the quad. Tolerance: 4e-3 of the
/// largest coefficient (the HDR target is half-float), for all but a few pixels where a corner switches sides of a
/// cell-centre plane between the rasterizer's point and the host's.
TEST(Render, GlslDirectionalLookupEqualsTheReference) {
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason();
  const LookupQuad q;
  const Scene& scene = q.scene;
  const GridSpec& grid = q.grid;
  const std::size_t cells = grid.cell_count();
  std::vector<std::uint8_t> solid(cells, 0);
  std::vector<float> field(cells * kGatherCoefficients, 0.0f);
  std::uint32_t state = 777u;
  auto next = [&state] {
    state = state * 1664525u + 1013904223u;
    return float(state >> 8) / float(1u << 24);
  };
  float largest = 0.0f;
  for (std::size_t c = 0; c < cells; ++c) {
    solid[c] = next() < 0.25f ? 1 : 0;
    if (solid[c] != 0) {
      // Surface records: one side, or two facing opposite ways, of random light and unit normal; some cells none.
      float* f = &field[c * kGatherCoefficients];
      const float kind = next();
      if (kind < 0.2f) continue;
      const glm::vec3 m =
          glm::normalize(glm::vec3(next() - 0.5f, next() - 0.5f, next() - 0.5f) + glm::vec3(0.0f, 0.0f, 1e-3f));
      for (int side = 0; side < (kind < 0.6f ? 1 : 2); ++side) {
        for (int k = 0; k < 3; ++k) {
          f[3 * side + k] = round_to_half(0.5f + 2.0f * next());
          f[(side == 0 ? kSurfaceRecordNormal0 : kSurfaceRecordNormal1) + k] = round_to_half(side == 0 ? m[k] : -m[k]);
          largest = std::max(largest, f[3 * side + k]);
        }
      }
      continue;
    }
    for (int ch = 0; ch < 3; ++ch) {
      // c0 in [0.5, 2.5], c1 of length up to c0: E stays mostly positive, and the clamp is exercised too.
      const float c0 = round_to_half(0.5f + 2.0f * next());
      float* f = &field[c * kGatherCoefficients + 4 * static_cast<std::size_t>(ch)];
      f[0] = c0;
      for (int k = 1; k < 4; ++k) f[k] = round_to_half(c0 * (next() - 0.5f) * 1.6f);
      largest = std::max(largest, c0);
    }
  }

  viewer::HeadlessContext context;
  viewer::Renderer renderer;
  renderer.set_scene(scene, grid, solid);
  renderer.set_lights({});
  renderer.upload_gather_field(field);
  const viewer::Camera& camera = q.camera;
  const int size = LookupQuad::kSize;
  viewer::RenderSettings settings = LookupQuad::volume_only();
  settings.gather = true;
  settings.normal_offset_cells = kGatherLookupOffset;
  renderer.render(camera, settings, size, size);
  const viewer::HdrImage hdr = renderer.read_hdr();
  ASSERT_EQ(hdr.width, size);
  const std::vector<glm::vec3>& points = q.points;
  const std::vector<glm::vec3>& normals = q.normals;
  const std::vector<std::size_t>& pixels = q.pixels;
  std::vector<glm::vec3> expected = reference_gather_lookup(grid, solid, field, points, normals, kGatherLookupOffset);
  for (glm::vec3& e : expected) e *= kInvPi;  // a white surface's radiance
  std::size_t positive = 0;
  for (const glm::vec3& e : expected) positive += e.x > 0.0f ? 1 : 0;
  double worst = 0.0;
  const std::size_t off = pixels_off(hdr, pixels, expected, 4e-3 * kInvPi * largest, worst);
  EXPECT_GT(positive, pixels.size() / 2);
  EXPECT_LE(off, pixels.size() / 200) << off << " of " << pixels.size() << " pixels differ, by up to " << worst;
}

using test::add_quad;

/// A 2 x 2 white (0.8) floor at y = 0 facing up, material 0.
Scene floor_scene() {
  Scene scene;
  scene.name = "floor";
  scene.materials.push_back({"floor", glm::vec3(0.8f)});
  add_quad(scene, {-1, 0, -1}, {-1, 0, 1}, {1, 0, 1}, {1, 0, -1}, 0);
  return scene;
}

/// Looking straight down at the floor from 3 above.
viewer::Camera top_camera() {
  viewer::Camera camera;
  camera.eye = {0.0f, 3.0f, 0.0f};
  camera.target = {0.0f, 0.0f, 0.0f};
  camera.up = {0.0f, 0.0f, -1.0f};
  camera.fov_y_degrees = 45.0f;
  camera.near_plane = 0.1f;
  camera.far_plane = 10.0f;
  return camera;
}

/// Where the ray through the centre of pixel (x, y) meets the plane at height `y_plane`.
glm::vec3 pixel_on_plane(const viewer::Camera& camera, int x, int y, int size, float y_plane) {
  const glm::mat4 inverse = glm::inverse(camera.view_projection(1.0f));
  const glm::vec2 ndc((float(x) + 0.5f) / float(size) * 2.0f - 1.0f, 1.0f - (float(y) + 0.5f) / float(size) * 2.0f);
  const glm::vec4 near_point = inverse * glm::vec4(ndc, -1.0f, 1.0f), far_point = inverse * glm::vec4(ndc, 1.0f, 1.0f);
  const glm::vec3 a = glm::vec3(near_point) / near_point.w, b = glm::vec3(far_point) / far_point.w;
  return a + (b - a) * ((y_plane - a.y) / (b.y - a.y));
}

glm::vec3 hdr_pixel(const viewer::HdrImage& image, int x, int y) {
  const std::size_t p = (std::size_t(y) * std::size_t(image.width) + std::size_t(x)) * 3;
  return {image.rgb[p], image.rgb[p + 1], image.rgb[p + 2]};
}

/// The direct light of `lights` (irradiance, no shadows) on a surface at `point` with unit normal `normal`: the
/// definition, incident_light().
glm::vec3 direct_irradiance(const std::vector<Light>& lights, const glm::vec3& point, const glm::vec3& normal) {
  glm::vec3 sum(0.0f);
  for (const Light& light : lights) {
    const IncidentLight in = incident_light(light, point);
    sum += in.irradiance * std::max(0.0f, glm::dot(normal, in.to_light));
  }
  return sum;
}

/// `scene` lit by `lights` only (direct, no ambient, shadows on), as linear HDR, `size` pixels square; the
/// displayed image goes to test-output/direct/NAME.png, to look at.
viewer::HdrImage render_direct(viewer::Renderer& renderer, const Scene& scene, const std::vector<Light>& lights,
                               const viewer::Camera& camera, int size, const std::string& name) {
  const GridSpec grid = fit_grid(scene.bounds(), 8);
  renderer.set_scene(scene, grid, std::vector<std::uint8_t>(grid.cell_count(), 0));
  renderer.set_lights(lights);
  viewer::RenderSettings settings;
  settings.lighting = viewer::LightingMode::Direct;
  settings.ambient = 0.0f;
  renderer.render(camera, settings, size, size);
  write_file_atomic(test::output_dir("direct") / (name + ".png"), png_bytes(renderer.read_image()));
  return renderer.read_hdr();
}

/// The direct term of a spot light and of a point light with a range equals incident_light() times the cosine
/// and the base colour on an open floor, pixel by pixel (tolerance: the half-float target's rounding): the spot's
/// cone is lit inside, falls off between the cones, and is black outside; the range ends the point light.
TEST(Render, DirectLightFollowsTheDefinitionOfIncidentLight) {
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason();
  const Scene scene = floor_scene();
  Light spot;
  spot.name = "spot";
  spot.type = LightType::Spot;
  spot.position = {0.1f, 1.0f, -0.05f};
  spot.direction = glm::normalize(glm::vec3(0.2f, -1.0f, 0.1f));
  spot.color = {3.0f, 2.0f, 1.0f};
  spot.inner_cone = glm::radians(15.0f);
  spot.outer_cone = glm::radians(25.0f);
  Light ranged;
  ranged.name = "point with a range";
  ranged.position = {-0.2f, 0.6f, 0.1f};
  ranged.color = {1.0f, 1.5f, 2.0f};
  ranged.range = 1.2f;

  viewer::HeadlessContext context;
  viewer::Renderer renderer;
  const viewer::Camera camera = top_camera();
  const int size = 128;
  for (const Light& light : {spot, ranged}) {
    const viewer::HdrImage hdr =
        render_direct(renderer, scene, {light}, camera, size, light.type == LightType::Spot ? "spot" : "ranged");
    ASSERT_EQ(hdr.width, size);
    std::size_t compared = 0, off = 0, lit = 0, dark = 0;
    double worst = 0.0;
    float peak = 0.0f;
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        const glm::vec3 p = pixel_on_plane(camera, x, y, size, 0.0f);
        if (std::fabs(p.x) > 0.97f || std::fabs(p.z) > 0.97f) continue;
        const glm::vec3 expected = 0.8f * kInvPi * direct_irradiance({light}, p, {0.0f, 1.0f, 0.0f});
        const glm::vec3 actual = hdr_pixel(hdr, x, y);
        peak = std::max({peak, expected.x, expected.y, expected.z});
        const float d = std::max(
            {std::fabs(actual.x - expected.x), std::fabs(actual.y - expected.y), std::fabs(actual.z - expected.z)});
        ++compared;
        if (d > 2e-3f * std::max({expected.x, expected.y, expected.z}) + 1e-4f) {
          ++off;
          worst = std::max(worst, double(d));
        }
        if (light.type == LightType::Spot) {
          const float angle = std::acos(glm::dot(glm::normalize(p - light.position), light.direction));
          if (angle < light.inner_cone - 0.02f) lit += actual.y > 0.5f * expected.y && expected.y > 0.0f ? 1 : 0;
          if (angle > light.outer_cone + 0.02f) dark += actual == glm::vec3(0.0f) ? 1 : 0;
        }
      }
    }
    EXPECT_GT(compared, std::size_t(size * size / 2)) << light.name;
    EXPECT_GT(peak, 0.5f * kInvPi) << light.name;
    // A pixel's centre and the rasterizer's sample differ by rounding only; where the spot's falloff is steep
    // that is a little light: a thin ring of pixels may differ.
    EXPECT_LE(off, compared / 200) << light.name << ": " << off << " of " << compared << " pixels differ, by up to "
                                   << worst;
    if (light.type == LightType::Spot) {
      EXPECT_GT(lit, std::size_t(100)) << "inside the inner cone";
      EXPECT_GT(dark, compared / 2) << "outside the outer cone";
    }
  }
}

/// A directional light shining slantwise past a square plate above the floor: the plate's shadow on the floor is
/// black (shadowed by the orthographic map), the floor beside it and the plate's top get E cos(angle) x 0.8.
TEST(Render, DirectionalLightCastsAShadow) {
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason();
  Scene scene = floor_scene();
  const float h = 0.5f, r = 0.2f;
  add_quad(scene, {-r, h, -r}, {-r, h, r}, {r, h, r}, {r, h, -r}, 0);
  Light sun;
  sun.name = "sun";
  sun.type = LightType::Directional;
  sun.direction = glm::normalize(glm::vec3(0.6f, -1.0f, 0.0f));
  sun.color = glm::vec3(1.5f);
  const float lit_value = 0.8f * kInvPi * 1.5f * -sun.direction.y;

  viewer::HeadlessContext context;
  viewer::Renderer renderer;
  const viewer::Camera camera = top_camera();
  const int size = 128;
  const viewer::HdrImage hdr = render_direct(renderer, scene, {sun}, camera, size, "directional");
  ASSERT_EQ(hdr.width, size);
  std::size_t shadowed = 0, shadowed_dark = 0, open = 0, open_right = 0, plate = 0, plate_right = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const glm::vec3 actual = hdr_pixel(hdr, x, y);
      const bool right = std::fabs(actual.x - lit_value) <= 3e-3f * lit_value;
      const glm::vec3 on_plate = pixel_on_plane(camera, x, y, size, h);
      const float plate_margin = std::max(std::fabs(on_plate.x), std::fabs(on_plate.z)) - r;
      if (plate_margin < -0.02f) {
        ++plate;
        plate_right += right ? 1 : 0;
        continue;
      }
      if (plate_margin < 0.02f) continue;  // the plate's edge
      const glm::vec3 p = pixel_on_plane(camera, x, y, size, 0.0f);
      if (std::fabs(p.x) > 0.97f || std::fabs(p.z) > 0.97f) continue;
      // Where the ray from p towards the sun crosses the plate's height.
      const glm::vec3 q = p - sun.direction * (h / -sun.direction.y);
      const float margin = std::max(std::fabs(q.x), std::fabs(q.z)) - r;
      if (margin < -0.03f) {
        ++shadowed;
        shadowed_dark += actual == glm::vec3(0.0f) ? 1 : 0;
      } else if (margin > 0.03f) {
        ++open;
        open_right += right ? 1 : 0;
      }
    }
  }
  EXPECT_GT(shadowed, std::size_t(100));
  EXPECT_EQ(shadowed_dark, shadowed) << "the plate's shadow on the floor";
  EXPECT_GT(open, std::size_t(size * size / 3));
  EXPECT_EQ(open_right, open) << "the floor in the sun: " << lit_value;
  EXPECT_GT(plate, std::size_t(200));
  EXPECT_EQ(plate_right, plate) << "the plate's top";
}

/// The emissive surfaces as proxies: a small panel one emitter, a wide one 2 x 2, a double-sided one on both sides;
/// their intensities add up to emission x area per side, and each sits just off the surface along its normal.
TEST(Render, EmissiveSurfacesBecomeEmitterProxies) {
  const Scene cornell = builtin_scene("cornell");
  const std::vector<Light> proxies = viewer::emitter_proxies(cornell);
  ASSERT_EQ(proxies.size(), 4u) << "the Cornell box's light, 130 x 105 mm, is wider than a tenth of the diagonal";
  glm::dvec3 total(0.0);
  for (const Light& l : proxies) {
    EXPECT_EQ(l.type, LightType::Emitter);
    EXPECT_EQ(l.direction, glm::vec3(0.0f, -1.0f, 0.0f));
    EXPECT_LT(l.position.y, 548.8f);
    EXPECT_GT(l.position.y, 546.0f);
    EXPECT_GT(l.position.x, 213.0f);
    EXPECT_LT(l.position.x, 343.0f);
    EXPECT_GT(l.position.z, 227.0f);
    EXPECT_LT(l.position.z, 332.0f);
    total += glm::dvec3(l.color);
  }
  const glm::dvec3 expected = glm::dvec3(18.387, 10.9873, 2.75357) * (130.0 * 105.0);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(total[c], expected[c], 1e-4 * expected[c]);

  Scene small = floor_scene();
  small.materials.push_back({"panel", glm::vec3(0.5f), glm::vec3(2.0f, 1.0f, 0.5f), true});
  add_quad(small, {-0.1f, 0.8f, -0.1f}, {0.1f, 0.8f, -0.1f}, {0.1f, 0.8f, 0.1f}, {-0.1f, 0.8f, 0.1f}, 1);
  const std::vector<Light> two = viewer::emitter_proxies(small);
  ASSERT_EQ(two.size(), 2u) << "one small double-sided panel: one proxy per side";
  EXPECT_EQ(two[0].direction, glm::vec3(0.0f, -1.0f, 0.0f));
  EXPECT_EQ(two[1].direction, glm::vec3(0.0f, 1.0f, 0.0f));
  for (const Light& l : two) EXPECT_NEAR(l.color.x, 2.0f * 0.04f, 1e-6f);
  EXPECT_TRUE(viewer::emitter_proxies(floor_scene()).empty());
}

/// An emissive panel over the floor: seen from below its front shows its emission exactly; seen from above, its
/// back shows nothing when one-sided and the emission when double-sided; the floor under it is lit by its proxies
/// as incident_light() defines, not shadowed by the panel itself, and within a few per cent of the exact
/// irradiance of the panel (emitter_lights() cut fine).
TEST(Render, EmissivePanelShowsItsEmissionAndLightsTheFloor) {
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason();
  const glm::vec3 emission(2.0f, 1.0f, 0.5f);
  const float h = 0.8f, r = 0.3f;
  viewer::HeadlessContext context;
  viewer::Renderer renderer;
  const int size = 256;
  for (const bool double_sided : {false, true}) {
    Scene scene = floor_scene();
    scene.materials.push_back({"panel", glm::vec3(0.5f), emission, double_sided});
    add_quad(scene, {-r, h, -r}, {r, h, -r}, {r, h, r}, {-r, h, r}, 1);  // facing down
    const std::string what = double_sided ? "double-sided" : "one-sided";

    viewer::Camera below;
    below.eye = {0.0f, 0.05f, 1.2f};
    below.target = {0.0f, h, 0.0f};
    below.fov_y_degrees = 30.0f;
    below.near_plane = 0.01f;
    below.far_plane = 10.0f;
    const viewer::HdrImage front = render_direct(renderer, scene, {}, below, size, what + "_below");
    const glm::vec3 centre = hdr_pixel(front, size / 2, size / 2);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(centre[c], emission[c], 2e-3f * emission[c]) << what << ", front";

    const viewer::Camera camera = top_camera();
    const viewer::HdrImage hdr = render_direct(renderer, scene, {}, camera, size, what + "_above");
    const glm::vec3 back = hdr_pixel(hdr, size / 2, size / 2);
    const glm::vec3 expected_back = double_sided ? emission : glm::vec3(0.0f);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(back[c], expected_back[c], 2e-3f * emission[c]) << what << ", back";

    // The floor beside the panel (seen past it from above): the proxies' light as defined, and near the exact.
    const std::vector<Light>& proxies = renderer.direct_lights();
    EXPECT_EQ(proxies.size(), double_sided ? 8u : 4u) << what;
    const std::vector<Light> exact = emitter_lights(scene, 0.02f);
    std::size_t compared = 0, off = 0;
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        const glm::vec3 on_panel = pixel_on_plane(camera, x, y, size, h);
        if (std::max(std::fabs(on_panel.x), std::fabs(on_panel.z)) < r + 0.02f) continue;
        const glm::vec3 p = pixel_on_plane(camera, x, y, size, 0.0f);
        if (std::max(std::fabs(p.x), std::fabs(p.z)) > 0.6f) continue;
        const glm::vec3 expected = 0.8f * kInvPi * direct_irradiance(proxies, p, {0.0f, 1.0f, 0.0f});
        const glm::vec3 actual = hdr_pixel(hdr, x, y);
        ++compared;
        off += glm::length(actual - expected) > 3e-3f * glm::length(expected) ? 1 : 0;
        const glm::vec3 truth = 0.8f * kInvPi * direct_irradiance(exact, p, {0.0f, 1.0f, 0.0f});
        EXPECT_NEAR(actual.x, truth.x, 0.1f * truth.x) << what << " at " << p.x << "," << p.z;
      }
    }
    EXPECT_GT(compared, std::size_t(500)) << what;
    EXPECT_LE(off, compared / 200) << what << ": " << off << " of " << compared << " floor pixels differ";
  }
}

/// More lights than the direct term draws: the brightest kMaxDirectLights, in their order, and one warning.
TEST(Render, TooManyLightsKeepsTheBrightestAndWarnsOnce) {
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason();
  const Scene scene = floor_scene();
  std::vector<Light> lights;
  for (int i = 0; i < viewer::Renderer::kMaxDirectLights + 3; ++i) {
    Light l;
    l.name = "light " + std::to_string(i);
    l.position = {0.1f * float(i) - 0.5f, 1.0f, 0.0f};
    l.color = glm::vec3(float((i * 7) % 11 + 1));  // all different
    lights.push_back(l);
  }
  std::vector<float> brightness;
  for (const Light& l : lights) brightness.push_back(l.color.x);
  std::sort(brightness.begin(), brightness.end());
  const float cut = brightness[3];  // the 3 dimmest are left out

  viewer::HeadlessContext context;
  viewer::Renderer renderer;
  const GridSpec grid = fit_grid(scene.bounds(), 8);
  renderer.set_scene(scene, grid, std::vector<std::uint8_t>(grid.cell_count(), 0));
  testing::internal::CaptureStderr();
  renderer.set_lights(lights);
  renderer.set_lights(lights);
  const std::string warnings = testing::internal::GetCapturedStderr();
  const std::vector<Light>& kept = renderer.direct_lights();
  ASSERT_EQ(kept.size(), std::size_t(viewer::Renderer::kMaxDirectLights));
  std::size_t next = 0;
  for (const Light& l : lights) {
    if (l.color.x < cut) continue;
    ASSERT_LT(next, kept.size());
    EXPECT_EQ(kept[next++].name, l.name);
  }
  EXPECT_NE(warnings.find("11 lights"), std::string::npos) << warnings;
  EXPECT_EQ(warnings.find("warning"), warnings.rfind("warning")) << "once: " << warnings;
}

/// The host-copy path puts into the RGBA16F texture exactly what the kernel wrote: bit for bit with half
/// storage, and rounded to half (as the texture stores it) with float storage.
TEST(Render, HostCopyUploadsExactlyWhatTheKernelWrote) {
  IRVOL_REQUIRE_GL_AND_CL();
  const Scene scene = builtin_scene("cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 20);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  viewer::HeadlessContext context;
  viewer::Renderer renderer;
  renderer.set_scene(scene, grid, solid);
  // The point light that stood in for the box's emissive quad (builtin.cpp): any held light will do here.
  Light light;
  light.position = {278.0f, 540.0f, 279.5f};
  light.color = {18.387f, 10.9873f, 2.75357f};
  for (const Storage storage : {Storage::Half, Storage::Float}) {
    SimulationParams params;
    params.storage = storage;
    Simulation simulation(test::all_devices().front(), grid, solid, params);
    simulation.set_lights({light});
    simulation.reset();
    simulation.step(37);
    const viewer::UploadTimings timings = viewer::HostCopyUpload().upload(simulation, renderer);
    EXPECT_GE(timings.read_ms, 0.0);
    const std::vector<float> written = simulation.download_light();

    std::vector<float> texture(grid.cell_count() * 4, -1.0f);
    glBindTexture(GL_TEXTURE_3D, renderer.light_texture());
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glGetTexImage(GL_TEXTURE_3D, 0, GL_RGBA, GL_FLOAT, texture.data());
    ASSERT_EQ(glGetError(), static_cast<GLenum>(GL_NO_ERROR));
    std::size_t mismatches = 0, nonzero = 0;
    for (std::size_t c = 0; c < grid.cell_count(); ++c) {
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const float kernel = written[3 * c + ch];
        const float expected = storage == Storage::Half ? kernel : round_to_half(kernel);
        if (texture[4 * c + ch] != expected) ++mismatches;
        if (kernel != 0.0f) ++nonzero;
      }
    }
    EXPECT_EQ(mismatches, 0u) << to_string(storage) << " storage";
    EXPECT_GT(nonzero, grid.cell_count()) << "the light should have spread";
  }
}

TEST(Render, BadRequestsFailWithAMessage) {
  const std::string exe = IRVOL_EXE;
  const fs::path dir = test::output_dir("bad");
  struct Case {
    std::string arguments, message;
  };
  for (const Case& c : {Case{"render no-such-scene.glb --out " + (dir / "a.png").string(), "no-such-scene.glb"},
                        Case{"render builtin:cornell", "--out"},
                        Case{"render --camera 1,2,3 --out " + (dir / "a.png").string(), "--camera"},
                        Case{"render --width 0 --out " + (dir / "a.png").string(), "--width"},
                        Case{"render --lighting sun --out " + (dir / "a.png").string(), "--lighting"}}) {
    const test::CommandResult r = test::run_command(exe + " " + c.arguments);
    EXPECT_EQ(r.exit_code, 1) << c.arguments << "\n" << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.arguments << "\n" << r.output;
    EXPECT_EQ(r.output.find("terminate"), std::string::npos) << r.output;
  }
  EXPECT_FALSE(fs::exists(dir / "a.png"));
}

// irvol pathtrace (method.md section 15) from the command line: the image and its direct and indirect parts as
// OpenEXR of the size asked, finite, the whole the sum of its parts, and a picture; bad requests refused before any
// work, writing nothing.
TEST(Render, PathTraceWritesTheImageItsPartsAndRefusesBadRequests) {
  const fs::path dir = test::output_dir("pathtrace");
  for (const char* name : {"pt.exr", "pt-direct.exr", "pt-indirect.exr", "pt.png", "bad.exr"}) fs::remove(dir / name);
  const std::string exe = IRVOL_EXE;
  const test::CommandResult r =
      test::run_command(exe + " pathtrace builtin:cornell --width 24 --height 16 --samples 4 --out " +
                        (dir / "pt.exr").string() + " --png " + (dir / "pt.png").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("path-traced 24x16, 4 samples a pixel"), std::string::npos) << r.output;
  const auto load = [](const fs::path& path) {
    float* rgba = nullptr;
    int width = 0, height = 0;
    const char* error = nullptr;
    std::vector<float> pixels;
    EXPECT_EQ(LoadEXR(&rgba, &width, &height, path.c_str(), &error), TINYEXR_SUCCESS) << path << (error ? error : "");
    if (rgba) {
      EXPECT_EQ(width, 24);
      EXPECT_EQ(height, 16);
      pixels.assign(rgba, rgba + 4 * width * height);
      std::free(rgba);
    }
    return pixels;
  };
  const std::vector<float> total = load(dir / "pt.exr");
  const std::vector<float> direct = load(dir / "pt-direct.exr");
  const std::vector<float> indirect = load(dir / "pt-indirect.exr");
  ASSERT_EQ(total.size(), 24u * 16u * 4u);
  ASSERT_EQ(direct.size(), total.size());
  ASSERT_EQ(indirect.size(), total.size());
  float brightest = 0.0f, brightest_indirect = 0.0f;
  for (std::size_t p = 0; p < total.size(); ++p) {
    if (p % 4 == 3) continue;
    ASSERT_TRUE(std::isfinite(total[p]) && direct[p] >= 0.0f && indirect[p] >= 0.0f) << p;
    EXPECT_NEAR(total[p], direct[p] + indirect[p], 1e-3f * std::max(1.0f, total[p])) << p;
    brightest = std::max(brightest, total[p]);
    brightest_indirect = std::max(brightest_indirect, indirect[p]);
  }
  EXPECT_GT(brightest, 0.1f);
  EXPECT_GT(brightest_indirect, 0.0f);
  EXPECT_EQ(test::read_png(dir / "pt.png").width, 24);

  for (const auto& [arguments, expected] : std::vector<std::pair<std::string, std::string>>{
           {"--samples 0 --out " + (dir / "bad.exr").string(), "--samples 0: expected 1 to 1000000"},
           {"--out " + (dir / "bad.png").string(), "irvol writes exr there; name the file *.exr"},
           {"--out " + (dir / "bad.exr").string() + " --png " + (dir / "bad.jpg").string(), "name the file *.png"},
           {"", "pathtrace: --out image.exr is required"}}) {
    SCOPED_TRACE(arguments);
    const test::CommandResult bad = test::run_command(exe + " pathtrace builtin:cornell " + arguments);
    EXPECT_EQ(bad.exit_code, 1) << bad.output;
    EXPECT_NE(bad.output.find(expected), std::string::npos) << bad.output;
  }
  EXPECT_FALSE(fs::exists(dir / "bad.exr"));
}

// The renderer's direct light against the path tracer's (`irvol render --lighting direct` and `irvol pathtrace`'s
// direct part, the same camera), measured as `irvol compare` measures pictures: 4 x 4 pixel blocks face by face,
// emitters and faces' outlines left out (a path tracer's pixel there mixes both sides; a rasterizer's does not). The
// emitter proxies' shadows are filtered to the penumbra of the area they stand for, which hard shadows miss.
TEST(Render, DirectLightAgreesWithThePathTracersDirectLight) {
  IRVOL_REQUIRE_GL_AND_CL();
  const fs::path dir = test::output_dir("direct_light");
  const std::string exe = IRVOL_EXE;
  const int size = 128;
  const std::string frame = " --width " + std::to_string(size) + " --height " + std::to_string(size);
  const test::CommandResult rendered =
      test::run_command(exe + " render builtin:cornell --resolution 16 --lighting direct --ambient 0" + frame +
                        " --out " + (dir / "render.png").string() + " --hdr " + (dir / "render.exr").string());
  ASSERT_EQ(rendered.exit_code, 0) << rendered.output;
  const test::CommandResult traced = test::run_command(exe + " pathtrace builtin:cornell --samples 256" + frame +
                                                       " --out " + (dir / "pt.exr").string());
  ASSERT_EQ(traced.exit_code, 0) << traced.output;
  // Both, and side by side as a picture to look at (direct_light/compared.png).
  Image compared;
  compared.width = 2 * size;
  compared.height = size;
  compared.rgb.assign(static_cast<std::size_t>(3 * compared.width * compared.height), 0);
  const auto load = [&](const fs::path& path, int column) {
    float* rgba = nullptr;
    int width = 0, height = 0;
    const char* error = nullptr;
    std::vector<glm::vec3> pixels;
    EXPECT_EQ(LoadEXR(&rgba, &width, &height, path.c_str(), &error), TINYEXR_SUCCESS) << path << (error ? error : "");
    if (rgba && width == size && height == size) {
      for (int p = 0; p < width * height; ++p) {
        pixels.emplace_back(rgba[4 * p], rgba[4 * p + 1], rgba[4 * p + 2]);
        for (int c = 0; c < 3; ++c) {
          compared.rgb[static_cast<std::size_t>(3 * ((p / size) * compared.width + column * size + p % size) + c)] =
              srgb_byte(1.5f * rgba[4 * p + c]);
        }
      }
    }
    std::free(rgba);
    return pixels;
  };
  const std::vector<glm::vec3> render = load(dir / "render.exr", 0);
  const std::vector<glm::vec3> reference = load(dir / "pt-direct.exr", 1);
  write_file_atomic(dir / "compared.png", png_bytes(compared));
  ASSERT_EQ(render.size(), static_cast<std::size_t>(size * size));
  ASSERT_EQ(reference.size(), render.size());

  const Scene scene = load_scene("builtin:cornell");
  const viewer::Camera view = viewer::default_camera(scene);
  const std::vector<Patch> patches = make_patches(scene, 0.05f * glm::length(scene.bounds().extent()));
  const RayCaster caster(scene);
  const PrimaryHits hits =
      cast_primary_rays(caster, patches, PictureCamera{view.eye, view.target, view.up, view.fov_y_degrees}, size, size);
  const PictureRegions regions = picture_regions(scene, patches, hits);
  const ImageComparison c = compare_images(reference, std::vector<glm::vec3>(reference.size(), glm::vec3(0.0f)), render,
                                           regions, size, size, 4);
  std::cout << "direct light against the path tracer's: relative RMSE " << c.whole.relative_rmse << ", correlation "
            << c.whole.correlation << ", mean ratio " << c.whole.mean_ratio << " over " << c.whole.blocks
            << " blocks\n";
  for (std::size_t r = 0; r < regions.names.size(); ++r) {
    if (c.regions[r].blocks >= 8 && std::isfinite(c.regions[r].relative_rmse)) {
      std::cout << "  " << regions.names[r] << ": " << c.regions[r].relative_rmse << ", mean " << c.regions[r].mean_ratio
                << " (" << c.regions[r].blocks << ")\n";
    }
  }
  ASSERT_GT(c.whole.blocks, 500u);
  // Measured 0.035 (hard shadows: 0.041); the floor's shadows of the blocks 0.029 (0.044).
  EXPECT_LT(c.whole.relative_rmse, 0.038);
  EXPECT_NEAR(c.whole.mean_ratio, 1.0, 0.03);
}

}  // namespace
}  // namespace irvol
