#include "irvol/scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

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

Scene load_scene(const std::string& spec, std::optional<double> time) {
  const std::string prefix = "builtin:";
  if (spec.compare(0, prefix.size(), prefix) == 0) {
    // The same argument check as load_gltf's, so a caller's bad time is refused whatever the scene.
    if (time && !std::isfinite(*time)) throw UsageError("the animation time must be a finite number of seconds");
    return builtin_scene(spec.substr(prefix.size()));
  }
  return load_gltf(spec, time);
}

void append_box(Scene& scene, const glm::vec3& lo, const glm::vec3& hi, std::uint32_t material) {
  const auto first = static_cast<std::uint32_t>(scene.positions.size());
  for (std::uint32_t corner = 0; corner < 8; ++corner) {
    scene.positions.emplace_back((corner & 1u) ? hi.x : lo.x, (corner & 2u) ? hi.y : lo.y, (corner & 4u) ? hi.z : lo.z);
  }
  // Corners 0..7 by bits (x, y, z); each face's four corners counter-clockwise from outside.
  constexpr std::uint32_t kFaces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2},
                                          {1, 3, 7, 5}};
  for (const auto& f : kFaces) {
    scene.indices.insert(scene.indices.end(), {first + f[0], first + f[1], first + f[2]});
    scene.indices.insert(scene.indices.end(), {first + f[0], first + f[2], first + f[3]});
    scene.triangle_material.push_back(material);
    scene.triangle_material.push_back(material);
  }
}

void move_node(Scene& scene, std::size_t node, const glm::vec3& offset, float yaw) {
  if (node >= scene.nodes.size()) {
    throw UsageError(scene.name + ": node " + std::to_string(node) + " does not exist (" +
                     std::to_string(scene.nodes.size()) + " nodes)");
  }
  // The node and its descendants: parents come before their children.
  std::vector<bool> moved(scene.nodes.size(), false);
  moved[node] = true;
  for (std::size_t n = node + 1; n < scene.nodes.size(); ++n) {
    const int parent = scene.nodes[n].parent;
    moved[n] = parent >= 0 && moved[static_cast<std::size_t>(parent)];
  }
  const glm::vec3 pivot = scene.nodes[node].origin;
  const float c = std::cos(yaw), s = std::sin(yaw);
  const auto turn = [&](const glm::vec3& v) { return glm::vec3(c * v.x + s * v.z, v.y, -s * v.x + c * v.z); };
  for (std::size_t n = 0; n < scene.nodes.size(); ++n) {
    if (!moved[n]) continue;
    SceneNode& part = scene.nodes[n];
    for (std::size_t v = part.first_vertex; v < part.first_vertex + part.vertex_count && v < scene.positions.size();
         ++v) {
      scene.positions[v] = pivot + turn(scene.positions[v] - pivot) + offset;
    }
    for (std::size_t l = part.first_light; l < part.first_light + part.light_count && l < scene.lights.size(); ++l) {
      Light& light = scene.lights[l];
      light.position = pivot + turn(light.position - pivot) + offset;
      light.direction = turn(light.direction);
    }
    part.origin = pivot + turn(part.origin - pivot) + offset;
  }
}

Bounds animation_bounds(const std::string& spec) {
  const std::string prefix = "builtin:";
  if (spec.compare(0, prefix.size(), prefix) == 0) return builtin_scene(spec.substr(prefix.size())).bounds();
  return gltf_animation_bounds(spec);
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

namespace irvol {

std::string to_string(LightType type) {
  switch (type) {
    case LightType::Point:
      return "point";
    case LightType::Spot:
      return "spot";
    case LightType::Directional:
      return "directional";
    case LightType::Emitter:
      return "emitter";
  }
  return "unknown";
}

IncidentLight incident_light(const Light& light, const glm::vec3& point) {
  IncidentLight in;
  if (light.type == LightType::Directional) {
    in.to_light = -light.direction;
    in.distance = std::numeric_limits<float>::infinity();
    in.irradiance = light.color;
    return in;
  }
  const glm::vec3 d = light.position - point;
  const float distance2 = glm::dot(d, d);
  if (!(distance2 > 0.0f)) return in;
  in.distance = std::sqrt(distance2);
  in.to_light = d / in.distance;
  float factor = 1.0f / distance2;
  // cosine of the angle between the light's axis and the direction from the light to the point
  const float axis_cos = -glm::dot(light.direction, in.to_light);
  if (light.type == LightType::Spot) {
    const float cos_outer = std::cos(light.outer_cone);
    const float cos_inner = std::cos(light.inner_cone);
    const float t = std::clamp((axis_cos - cos_outer) / std::max(1e-3f, cos_inner - cos_outer), 0.0f, 1.0f);
    factor *= t * t;
  } else if (light.type == LightType::Emitter) {
    factor *= std::max(0.0f, axis_cos);
  }
  if (light.range > 0.0f) {
    const float q = in.distance / light.range;
    factor *= std::clamp(1.0f - q * q * q * q, 0.0f, 1.0f);
  }
  in.irradiance = light.color * factor;
  return in;
}

bool has_emissive_surfaces(const Scene& scene) {
  for (std::uint32_t m : scene.triangle_material) {
    if (m < scene.materials.size()) {
      const glm::vec3& e = scene.materials[m].emission;
      if (e.x > 0.0f || e.y > 0.0f || e.z > 0.0f) return true;
    }
  }
  return false;
}

std::string lights_facing_report(const Scene& scene) {
  if (scene.lights.empty() || has_emissive_surfaces(scene)) return {};
  bool any_area = false;
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const glm::dvec3 a(scene.positions[scene.indices[3 * t]]);
    const glm::dvec3 b(scene.positions[scene.indices[3 * t + 1]]);
    const glm::dvec3 c(scene.positions[scene.indices[3 * t + 2]]);
    const glm::dvec3 normal = glm::cross(b - a, c - a);  // towards the counter-clockwise (front) side
    if (normal == glm::dvec3(0.0)) continue;
    any_area = true;
    const std::uint32_t m = scene.triangle_material[t];
    const bool double_sided = m < scene.materials.size() && scene.materials[m].double_sided;
    for (const Light& light : scene.lights) {
      const double side = light.type == LightType::Directional ? -glm::dot(normal, glm::dvec3(light.direction))
                                                               : glm::dot(normal, glm::dvec3(light.position) - a);
      if (side > 0.0 || (double_sided && side < 0.0)) return {};
    }
  }
  if (!any_area) return {};
  const std::size_t n = scene.lights.size();
  return "no surface faces any light: every triangle's front (counter-clockwise) side faces away from " +
         (n == 1 ? std::string("the one light") : "all " + std::to_string(n) + " lights") +
         "; the model may be wound the other way (set doubleSided, or flip the winding)";
}

std::vector<Light> emitter_lights(const Scene& scene, float spacing, int max_per_triangle) {
  if (!(spacing > 0.0f) || !std::isfinite(spacing)) {
    throw UsageError("emitter sample spacing must be positive and finite");
  }
  std::vector<Light> emitters;
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const std::uint32_t m = scene.triangle_material[t];
    if (m >= scene.materials.size()) continue;
    const Material& material = scene.materials[m];
    const glm::vec3& e = material.emission;
    if (!(e.x > 0.0f || e.y > 0.0f || e.z > 0.0f)) continue;
    const glm::vec3 v0 = scene.positions[scene.indices[3 * t]];
    const glm::vec3 v1 = scene.positions[scene.indices[3 * t + 1]];
    const glm::vec3 v2 = scene.positions[scene.indices[3 * t + 2]];
    const glm::vec3 cross = glm::cross(v1 - v0, v2 - v0);
    const float twice_area = glm::length(cross);
    if (!(twice_area > 0.0f) || !std::isfinite(twice_area)) continue;
    const glm::vec3 normal = cross / twice_area;
    const float longest = std::max({glm::length(v1 - v0), glm::length(v2 - v1), glm::length(v0 - v2)});
    const int n = std::clamp(static_cast<int>(std::ceil(longest / spacing)), 1, max_per_triangle);
    const float piece_area = 0.5f * twice_area / static_cast<float>(n * n);
    const glm::vec3 du = (v1 - v0) / static_cast<float>(n);
    const glm::vec3 dv = (v2 - v0) / static_cast<float>(n);
    // Row i, piece j: the upright piece has corners (i, j), (i, j + 1), (i + 1, j) in (u, v) steps; the
    // inverted one (i, j + 1), (i + 1, j + 1), (i + 1, j). Their centroids:
    auto add = [&](const glm::vec3& centroid) {
      for (int side = 0; side < (material.double_sided ? 2 : 1); ++side) {
        Light l;
        l.name = "emitter " + std::to_string(t);
        l.type = LightType::Emitter;
        l.position = centroid;
        l.direction = side == 0 ? normal : -normal;
        l.color = e * piece_area;
        emitters.push_back(l);
      }
    };
    for (int i = 0; i < n; ++i) {
      for (int j = 0; i + j < n; ++j) {
        add(v0 + du * (static_cast<float>(i) + 1.0f / 3.0f) + dv * (static_cast<float>(j) + 1.0f / 3.0f));
        if (i + j + 1 < n) {
          add(v0 + du * (static_cast<float>(i) + 2.0f / 3.0f) + dv * (static_cast<float>(j) + 2.0f / 3.0f));
        }
      }
    }
  }
  return emitters;
}

}  // namespace irvol
