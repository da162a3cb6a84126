#include "irvol/scene.hpp"

#include <glm/common.hpp>
#include <glm/geometric.hpp>

#include "irvol/error.hpp"

namespace irvol {

void Bounds::add(const glm::vec3& p) {
  lo = glm::min(lo, p);
  hi = glm::max(hi, p);
}

Bounds Scene::bounds() const {
  Bounds b;
  for (std::uint32_t index : indices) b.add(positions.at(index));
  return b;
}

Scene load_scene(const std::string& spec) {
  const std::string prefix = "builtin:";
  if (spec.compare(0, prefix.size(), prefix) == 0) return builtin_scene(spec.substr(prefix.size()));
  return load_gltf(spec);
}

void check_has_surface(const Scene& scene) {
  if (scene.triangle_count() == 0) throw SceneError(scene.name + ": the scene has no triangles to voxelize");
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const glm::dvec3 a(scene.positions[scene.indices[3 * t]]);
    const glm::dvec3 b(scene.positions[scene.indices[3 * t + 1]]);
    const glm::dvec3 c(scene.positions[scene.indices[3 * t + 2]]);
    const glm::dvec3 n = glm::cross(b - a, c - a);
    if (n.x != 0.0 || n.y != 0.0 || n.z != 0.0) return;
  }
  throw SceneError(scene.name + ": all " + std::to_string(scene.triangle_count()) +
                   " triangles have zero area (degenerate mesh): there is no surface to voxelize");
}

}  // namespace irvol
