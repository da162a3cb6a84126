// Scenes: world-space triangle soups with diffuse materials and point lights.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

namespace irvol {

/// Axis-aligned box; empty() until a point is added.
struct Bounds {
  glm::vec3 lo{1e30f};
  glm::vec3 hi{-1e30f};
  bool empty() const { return lo.x > hi.x || lo.y > hi.y || lo.z > hi.z; }
  void add(const glm::vec3& p);
  glm::vec3 extent() const { return empty() ? glm::vec3(0.0f) : hi - lo; }
};

/// A diffuse material; base_color is linear RGB reflectance (glTF baseColorFactor.rgb).
struct Material {
  std::string name;
  glm::vec3 base_color{1.0f};
};

/// A point light: world position and HDR colour (colour already multiplied by intensity).
struct PointLight {
  std::string name;
  glm::vec3 position{0.0f};
  glm::vec3 color{1.0f};
};

/// A scene flattened to world space: every triangle of every node, transforms applied.
struct Scene {
  std::string name;                              ///< file path or "builtin:NAME"
  std::vector<glm::vec3> positions;              ///< world-space vertex positions
  std::vector<std::uint32_t> indices;            ///< three per triangle, into positions
  std::vector<std::uint32_t> triangle_material;  ///< one per triangle, into materials
  std::vector<Material> materials;               ///< never empty once loaded (a default white one)
  std::vector<PointLight> lights;
  std::vector<std::string> warnings;  ///< things skipped while loading (non-triangle primitives, ...)

  std::size_t triangle_count() const { return indices.size() / 3; }
  /// Bounds of the vertices that triangles actually use.
  Bounds bounds() const;
};

/// Loads a .gltf (external or data-URI buffers) or .glb file. Checks every range itself and never decodes
/// images; throws SceneError naming the file and JSON path on anything invalid.
Scene load_gltf(const std::filesystem::path& path);

/// Names accepted by builtin_scene(): "cornell", "corridor".
std::vector<std::string> builtin_scene_names();

/// Builds a built-in scene by name (without the "builtin:" prefix); throws UsageError for unknown names.
Scene builtin_scene(const std::string& name);

/// Loads "builtin:NAME" or a glTF path.
Scene load_scene(const std::string& spec);

/// Throws SceneError naming the scene when it has no surface to voxelize: no triangles at all ("the scene has
/// no triangles to voxelize"), or only triangles of zero area, points and segments ("all N triangles have zero
/// area (degenerate mesh)"). Returns normally as soon as one triangle has an area.
void check_has_surface(const Scene& scene);

}  // namespace irvol
