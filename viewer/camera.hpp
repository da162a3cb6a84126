// A pinhole camera and the default framing of a scene.
#pragma once
#include <string>

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include "irvol/scene.hpp"

namespace irvol::viewer {

/// Eye, target and up in world space, vertical field of view in degrees, and clip planes.
struct Camera {
  glm::vec3 eye{0.0f, 0.0f, 1.0f};
  glm::vec3 target{0.0f};
  glm::vec3 up{0.0f, 1.0f, 0.0f};
  float fov_y_degrees = 45.0f;
  float near_plane = 0.01f;
  float far_plane = 100.0f;

  glm::mat4 view() const;
  glm::mat4 projection(float aspect) const;
  /// Projection times view.
  glm::mat4 view_projection(float aspect) const;
};

/// The Cornell box's published camera (position (278, 273, -800), looking along +z, 39.3077 degrees) for
/// builtin:cornell; inside leg B for the closed builtin:corridor; for any other scene a three-quarter view from above
/// the +z side that fits the scene's bounding sphere in the field of view. Clip planes follow the scene's size.
Camera default_camera(const Scene& scene, float fov_y_degrees = 0.0f);

/// Where a camera stands and what it looks at.
struct EyeAndTarget {
  glm::vec3 eye{0.0f};
  glm::vec3 target{0.0f, 0.0f, 1.0f};
};

/// The default camera of `scene` moved to `placement`, with an up vector not parallel to the view direction and
/// the clip planes refitted to the scene. Throws UsageError when eye and target are the same point.
Camera camera_looking_at(const EyeAndTarget& placement, const Scene& scene, float fov_y_degrees);

}  // namespace irvol::viewer
