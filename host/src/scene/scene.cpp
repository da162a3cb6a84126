#include "irvol/scene.hpp"

#include <glm/common.hpp>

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

}  // namespace irvol
