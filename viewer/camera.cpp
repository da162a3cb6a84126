#include "camera.hpp"

#include <cmath>
#include <sstream>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>

#include "irvol/error.hpp"

namespace irvol::viewer {

namespace {

constexpr float kCornellFovDegrees = 39.3077f;  // 2 atan(12.5 / 35): 35 mm lens on 25 mm film

/// Near and far planes that keep the whole scene (bounding sphere) visible from `eye`.
void fit_clip_planes(Camera& camera, const Scene& scene) {
  const Bounds bounds = scene.bounds();
  const glm::vec3 centre = bounds.empty() ? glm::vec3(0.0f) : 0.5f * (bounds.lo + bounds.hi);
  const float radius = bounds.empty() ? 1.0f : std::max(0.5f * glm::length(bounds.extent()), 1e-6f);
  const float distance = glm::length(camera.eye - centre);
  camera.far_plane = distance + 2.0f * radius;
  // Depth precision: never closer than 1/1000 of the far plane.
  camera.near_plane = std::max(camera.far_plane * 1e-3f, distance - 1.5f * radius);
  if (camera.near_plane >= camera.far_plane) camera.near_plane = camera.far_plane * 1e-3f;
}

}  // namespace

glm::mat4 Camera::view() const { return glm::lookAt(eye, target, up); }

glm::mat4 Camera::projection(float aspect) const {
  return glm::perspective(glm::radians(fov_y_degrees), aspect, near_plane, far_plane);
}

glm::mat4 Camera::view_projection(float aspect) const { return projection(aspect) * view(); }

Camera default_camera(const Scene& scene, float fov_y_degrees) {
  Camera camera;
  if (scene.name == "builtin:cornell") {
    camera.eye = {278.0f, 273.0f, -800.0f};
    camera.target = {278.0f, 273.0f, 0.0f};
    camera.fov_y_degrees = fov_y_degrees > 0.0f ? fov_y_degrees : kCornellFovDegrees;
  } else if (scene.name == "builtin:corridor") {
    // The corridor is closed on every side: stand in leg B, looking down it past the red light.
    camera.eye = {9.4f, 2.2f, 4.0f};
    camera.target = {2.0f, 1.0f, 5.6f};
    camera.fov_y_degrees = fov_y_degrees > 0.0f ? fov_y_degrees : 70.0f;
  } else {
    const Bounds bounds = scene.bounds();
    const glm::vec3 centre = bounds.empty() ? glm::vec3(0.0f) : 0.5f * (bounds.lo + bounds.hi);
    const float radius = bounds.empty() ? 1.0f : std::max(0.5f * glm::length(bounds.extent()), 1e-6f);
    camera.fov_y_degrees = fov_y_degrees > 0.0f ? fov_y_degrees : 45.0f;
    const float distance = radius / std::sin(glm::radians(0.5f * camera.fov_y_degrees));
    camera.target = centre;
    camera.eye = centre + distance * glm::normalize(glm::vec3(0.0f, 0.8f, 1.0f));
  }
  fit_clip_planes(camera, scene);
  return camera;
}

Camera camera_looking_at(const EyeAndTarget& placement, const Scene& scene, float fov_y_degrees) {
  Camera camera = default_camera(scene, fov_y_degrees);
  camera.eye = placement.eye;
  camera.target = placement.target;
  const glm::vec3 direction = camera.target - camera.eye;
  if (glm::length(direction) <= 0.0f) throw UsageError("the camera's eye and target are the same point");
  const glm::vec3 forward = glm::normalize(direction);
  camera.up = std::fabs(forward.y) > 0.999f ? glm::vec3(0.0f, 0.0f, 1.0f) : glm::vec3(0.0f, 1.0f, 0.0f);
  fit_clip_planes(camera, scene);
  return camera;
}

}  // namespace irvol::viewer
