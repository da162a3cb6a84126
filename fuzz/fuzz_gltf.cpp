// libFuzzer target: the glTF/GLB loader with irvol's own range checks, at rest and posed at 0.5 s (the animation
// checks run either way; posing evaluates every channel), then the grid fit, the CPU voxelizer, the interior fill
// and light placement on the rest pose. Every input must either load or be refused with a SceneError; a scene
// that loads must keep the loader's promises (indices in range, finite positions within 1e30, a material per
// triangle), and what follows must not fail except with irvol's documented errors.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "irvol/error.hpp"
#include "irvol/grid.hpp"
#include "irvol/scene.hpp"
#include "irvol/simulation.hpp"
#include "irvol/voxelize.hpp"

namespace {

namespace fs = std::filesystem;

/// The loader reads files: each input becomes scene.gltf in a directory of this process's own, so that relative
/// buffer URIs resolve inside it and nowhere else.
const fs::path& input_path() {
  static const fs::path path = [] {
    const fs::path dir = fs::temp_directory_path() / ("irvol-fuzz-gltf-" + std::to_string(::getpid()));
    fs::create_directories(dir);
    return dir / "scene.gltf";
  }();
  return path;
}

void check(bool condition) {
  if (!condition) __builtin_trap();
}

/// The loader's promises about a scene it returns.
void check_scene(const irvol::Scene& scene) {
  check(scene.indices.size() % 3 == 0);
  check(scene.triangle_material.size() == scene.triangle_count());
  check(!scene.materials.empty());
  for (std::uint32_t index : scene.indices) check(index < scene.positions.size());
  for (std::uint32_t material : scene.triangle_material) check(material < scene.materials.size());
  for (const glm::vec3& p : scene.positions) {
    for (int a = 0; a < 3; ++a) check(std::isfinite(p[a]) && std::fabs(p[a]) <= 1e30f);
  }
  for (const irvol::Light& light : scene.lights) {
    for (int a = 0; a < 3; ++a)
      check(std::isfinite(light.position[a]) && std::isfinite(light.color[a]) && light.color[a] >= 0.0f);
  }
  for (const irvol::SceneAnimation& animation : scene.animations) {
    check(std::isfinite(animation.start) && animation.start >= 0.0 && animation.end >= animation.start);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  {
    std::ofstream out(input_path(), std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  // Refused with a message: fine. Anything else escapes and is a finding.
  irvol::Scene scene;
  bool loaded = true;
  try {
    scene = irvol::load_gltf(input_path());
    check_scene(scene);
  } catch (const irvol::SceneError&) {
    loaded = false;
  }
  // Posing checks nothing less than the rest pose does, and changes no triangle count.
  try {
    const irvol::Scene posed = irvol::load_gltf(input_path(), 0.5);
    check(loaded);
    check_scene(posed);
    check(posed.triangle_count() == scene.triangle_count() && posed.animations.size() == scene.animations.size());
  } catch (const irvol::SceneError&) {
  }
  if (!loaded || scene.triangle_count() == 0) return 0;
  irvol::GridSpec grid;
  try {
    grid = irvol::fit_grid(scene.bounds(), 12);
  } catch (const irvol::UsageError&) {
    return 0;  // e.g. every vertex in one point: no cell size follows
  }
  check(grid.dims.x >= 3 && grid.dims.y >= 3 && grid.dims.z >= 3 && grid.dims.x <= 12 && grid.dims.y <= 12 &&
        grid.dims.z <= 12);
  check(std::isfinite(grid.cell_size) && grid.cell_size > 0.0f);
  std::vector<std::uint8_t> solid = irvol::voxelize_reference(scene, grid);
  check(solid.size() == grid.cell_count());
  irvol::fill_interior(solid, grid.dims);
  const std::vector<irvol::LightPlacement> placements = irvol::place_lights(grid, solid, scene.lights);
  check(placements.size() == scene.lights.size());
  for (const irvol::LightPlacement& p : placements) {
    if (p.injected)
      check(grid.inside(p.cell.x, p.cell.y, p.cell.z) && !solid[grid.index(p.cell.x, p.cell.y, p.cell.z)]);
  }
  return 0;
}
