// A path-traced reference image (docs/method.md section 15): Lambertian surfaces as irvol reads them (base colour,
// emission, one side or both), every punctual light, emissive surfaces; the same pictures the renderer draws, so that
// a volume's lighting can be held against an independent estimate of the same scene.
#pragma once
#include <cstdint>
#include <vector>

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include "irvol/scene.hpp"

namespace irvol {

struct PathTraceOptions {
  int width = 320;
  int height = 240;
  int samples = 64;        ///< paths per pixel (1 to 1e6)
  int max_bounces = 64;    ///< diffuse reflections a path takes at most (0 to 1000); Russian roulette from the fourth
  std::uint64_t seed = 1;  ///< the image is the same for the same seed, whatever the threads

  /// Throws UsageError naming the bad value.
  void validate() const;
};

/// Linear radiance per pixel, rows from the top, x fastest. Direct: what the camera sees emitted, and the light of
/// the lights and emissive surfaces reflected once into it; indirect: all that reflected more than once.
struct PathTraceImage {
  int width = 0;
  int height = 0;
  int samples = 0;
  std::vector<glm::vec3> direct;
  std::vector<glm::vec3> indirect;
  /// The standard error of the image's mean radiance (over its channels) against that mean: the noise level of the
  /// estimate as a whole (a pixel's own is about sqrt(pixels) times larger).
  double relative_error = 0.0;
  /// The variance of each pixel's estimate (its mean over the samples), per channel, of the indirect part and of the
  /// whole: what a comparison subtracts as the reference's own noise.
  std::vector<glm::vec3> indirect_variance;
  std::vector<glm::vec3> total_variance;

  std::vector<glm::vec3> total() const;
};

/// Path-traces `scene` seen by a camera given as its view-projection matrix (OpenGL clip space: x to the right, y
/// up, depth -1 near to 1 far), as the renderer's. Paths start at each pixel through a point jittered in it; at each
/// surface they sample every punctual light and one point of the emissive surfaces (by power) with a shadow ray, then
/// reflect in a cosine-distributed direction; rays that leave the scene see black. The back of a one-sided surface
/// neither reflects nor emits: a camera ray passes through it (so a camera outside a closed room sees into it, as in
/// compare's pictures), a reflected ray ends there. Multithreaded; deterministic for a seed.
PathTraceImage path_trace(const Scene& scene, const glm::mat4& view_projection, const PathTraceOptions& options);

}  // namespace irvol
