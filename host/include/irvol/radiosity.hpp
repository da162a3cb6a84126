// Progressive radiosity (shooting, Cohen et al. 1988) on patches of a scene's triangles, lit by its punctual
// lights and emissive surfaces: the reference the irradiance volume is measured against (docs/method.md
// section 8, `irvol compare`).
//
// Estimators, chosen so that every integral that has a closed form uses it and rays only decide visibility:
// - Point light: a patch's mean irradiance from intensity I is the exact area integral of I cos(theta) / r^2
//   over the patch divided by its area, I * Omega / A, with Omega the solid angle the patch subtends at the
//   light (Van Oosterom and Strackee's formula), counted for the sub-triangles a ray from the light reaches.
//   For a patch small against r this is I cos(theta) / r^2.
// - Spot light, or any light with a range: the same sum over the reached sub-triangles q of I * Omega_q, each
//   times the light's cone falloff and range window at q's sample point (incident_light() times d^2): cos / r^2
//   stays exact, the cone and window are constant per sub-triangle, so a cone edge is resolved to a
//   sub-triangle.
// - Directional light of irradiance E: E * max(0, cos) per patch (exact: it is uniform), times the share of the
//   exposed sub-triangles whose ray towards the light leaves the scene's bounds unblocked.
// - Emissive surfaces: a patch of an emissive material leaves with exitance pi * emission besides what it
//   reflects. Each emitting patch shoots that once, before the progressive loop, and what it gives the other
//   patches counts as their direct irradiance, as a punctual light's does (`direct` = punctual + first shot of
//   the emitters). The patch's own emission is not irradiance it receives.
// - Form factors F(i -> j): the mean over the shooter's sample points x of the exact point-to-triangle form
//   factor of j seen from x (Lambert's contour integral over j clipped to the half-space in front of x), times
//   a visibility ray from x to a sample point of j. Unoccluded, the only error is the quadrature over x.
// - Couplings G_ij = A_i F_ij, every ordered pair's estimated once and kept (where they fit in
//   RadiosityOptions::max_stored_couplings): a patch shoots many times, and its shots then only add up stored numbers.
// - Sample points: the centroids of the k x k sub-triangles of a patch (k = 2: 4 samples), deterministic.
// - Buried samples: a sample whose rays (along the normal and four tilted ones) mostly meet the backs of
//   one-sided triangles lies inside closed geometry (the floor under a wall). It is left out: the patch's
//   exposed area is its area times the share of samples kept, and it receives and shoots through the kept
//   samples only. Without this, the part of a patch under a wall absorbs light that it then cannot shoot, and
//   a closed scene no longer balances the power it emits (docs/accuracy.md). A double-sided triangle has no
//   back, so it never buries anything.
// - Partial visibility: one ray per sub-triangle of the receiver; where they disagree, each sub-triangle's
//   exact form factor (or solid angle, for a light) counts only where its ray arrives.
// Surfaces are one-sided, as glTF's front faces: the normal follows the counter-clockwise winding. A triangle of
// a double-sided material gives two patches per piece, the second with the reversed winding (its back side).
#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/scene.hpp"

namespace irvol {

/// One radiosity element: a triangle of the scene (or a piece of one), with its reflectance.
struct Patch {
  std::array<glm::vec3, 3> vertices;
  glm::vec3 centre{0.0f};
  glm::vec3 normal{0.0f};  ///< unit, from the counter-clockwise winding
  float area = 0.0f;
  glm::vec3 albedo{0.0f};       ///< diffuse reflectance, the material's base colour
  glm::vec3 emitted{0.0f};      ///< emitted exitance, pi times the material's emission (0 for non-emitters)
  std::uint32_t triangle = 0;   ///< the scene triangle it was cut from
  std::uint32_t divisions = 1;  ///< n: that triangle was cut into n x n patches (per side)
  bool back = false;            ///< the back side of a double-sided triangle: reversed winding, flipped normal
  /// The part of the patch outside closed geometry (a floor under a wall or a block is not a surface), and
  /// its centre: estimated by solve_radiosity() from the sample points, `area` and `centre` before that.
  float exposed_area = 0.0f;
  glm::vec3 exposed_centre{0.0f};
};

/// Splits every triangle into n x n similar pieces, n the smallest count that leaves no edge longer than
/// `patch_size` (world units); a double-sided triangle gives each piece twice, facing both ways. Degenerate
/// triangles (zero area) give no patches. Throws UsageError when `patch_size` is not positive and finite, or when
/// the patches would exceed `max_patches` (naming the count).
std::vector<Patch> make_patches(const Scene& scene, float patch_size, std::size_t max_patches = 2'000'000);

/// Finds the patch holding a point of a scene triangle, given as barycentric (u, v) (RayCaster::Hit), in
/// patches laid out by make_patches(): each triangle's n x n pieces are consecutive, row i (along v1 - v0)
/// after row i - 1, and in each row the upright piece j then the inverted piece j; a double-sided triangle's
/// n x n back patches follow in the same order (piece m's back is patch first + n^2 + m).
class PatchLocator {
 public:
  explicit PatchLocator(const std::vector<Patch>& patches);
  /// The front patch, or with `back` the back one; -1 when the triangle has no patches (degenerate, or out of
  /// range), or has no back side (one-sided) and `back` is asked for.
  std::int64_t find(std::int64_t triangle, float u, float v, bool back = false) const;

 private:
  std::vector<std::int64_t> first_;  // per triangle, -1 for none
  std::vector<std::uint32_t> divisions_;
  std::vector<bool> two_sided_;
};

/// Ray queries against a scene's triangles (Embree 3). Thread-safe for queries once built.
class RayCaster {
 public:
  /// Builds the acceleration structure of `scene`'s triangles (every triangle blocks rays from both sides).
  /// Throws Error when Embree fails.
  explicit RayCaster(const Scene& scene);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;

  /// True when a triangle lies on the open segment from `from` to `to` (its ends excluded by `margin`,
  /// a fraction of its length).
  bool occluded(const glm::vec3& from, const glm::vec3& to, float margin = 1e-4f) const;
  /// The nearest triangle along the ray, its distance and the hit's barycentric coordinates (the point is
  /// (1 - u - v) v0 + u v1 + v v2); triangle -1 when nothing is hit.
  struct Hit {
    std::int64_t triangle = -1;
    float distance = 0.0f;
    float u = 0.0f;
    float v = 0.0f;
  };
  Hit intersect(const glm::vec3& origin, const glm::vec3& direction) const;
  /// The nearest triangles along a ray, nearest first (of the 16 nearest): the first and every other within
  /// `coincident` (world units) beyond it. Where two closed meshes touch their faces lie on each other, the front
  /// of one and the back of the other at the same distance, and intersect() may report either.
  struct Hits {
    std::array<Hit, 16> hit;
    int count = 0;
  };
  Hits intersect_coincident(const glm::vec3& origin, const glm::vec3& direction, float coincident) const;
  /// Rays cast so far (both kinds), over all threads.
  std::uint64_t rays() const;
  /// The scene's bounds: a segment from inside them longer than their diagonal leaves them.
  const Bounds& bounds() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The solid angle of triangle (a, b, c) seen from `point`, in steradians (0 when the point lies in its plane).
double triangle_solid_angle(const glm::vec3& point, const glm::vec3& a, const glm::vec3& b, const glm::vec3& c);

/// Form factor from a differential area at `point` with unit normal `normal` to the triangle, unoccluded:
/// the part of the triangle behind the point's tangent plane is clipped away, and a triangle whose front
/// (counter-clockwise) side faces away from the point gives 0.
double point_to_triangle_form_factor(const glm::vec3& point, const glm::vec3& normal,
                                     const std::array<glm::vec3, 3>& triangle);

/// F(from -> to) by the estimator described at the top of this file, with k x k samples on each patch.
/// Without `caster` nothing occludes.
double estimate_form_factor(const Patch& from, const Patch& to, int k, const RayCaster* caster);

/// Mean irradiance on `patch` from a punctual light (any type), as described at the top of this file.
/// Without `caster` nothing occludes.
glm::vec3 direct_irradiance(const Patch& patch, const Light& light, int k, const RayCaster* caster);
/// The same for a point light of intensity `intensity` (per channel) at `position`.
glm::vec3 direct_irradiance(const Patch& patch, const glm::vec3& position, const glm::vec3& intensity, int k,
                            const RayCaster* caster);

/// Per patch, whether it faces geometry closer than `gap` (world units) in most directions at its exposed centre
/// or at one of three points 0.6 of the way from its centre to its corners: of five rays from the point (along
/// its normal, and tilted 60 degrees towards four sides), three or more meet a triangle within `gap`. Such a patch
/// faces a gap thinner than a grid of cells of about 2 x gap can hold (a lamp quad mounted a millimetre under the
/// ceiling: the ceiling above it sees only the lamp's back), and what it receives stays in the gap. False for patches
/// without exposed area.
std::vector<bool> patches_facing_thin_gaps(const std::vector<Patch>& patches, const RayCaster& caster, float gap);

/// The power a light emits, summed over channels, as solve_radiosity() counts it: point 4 pi I; spot
/// 2 pi I * integral over cos from cos(outer) to 1 of the falloff (closed form); emitter pi I; directional E
/// times the area of `bounds` projected across its direction (its flux into the scene's box). A range window
/// is not counted: the light it cuts off is never emitted.
double light_power(const Light& light, const Bounds& bounds);

/// How far a solve has got, for progress displays.
struct RadiosityProgress {
  double couplings_done = 1.0;  ///< the share of patches whose couplings are estimated (shots follow)
  int shots = 0;
  double unshot_fraction = 1.0;  ///< unshot power / emitted power
  double seconds = 0.0;
  bool finished = false;  ///< the last call
};

/// Options of solve_radiosity().
struct RadiosityOptions {
  float patch_size = 0.0f;  ///< world units; 0: 1/12 of the scene's largest extent
  /// Stop when the unshot power falls below this fraction of the emitted power. 1e-3 leaves the indirect light within
  /// 1 % of the converged answer in the Cornell box (0.01 left it 2.7 % low, against the path tracer).
  double tolerance = 0.001;
  int max_shots = 100000;
  int samples_per_side = 3;  ///< k: k x k sample points per patch
  std::size_t max_patches = 2'000'000;
  /// The most nonzero couplings kept (8 bytes each).
  /// Past it the estimate is given up and each shot estimates its shooter's afresh: the same solution, slower.
  std::size_t max_stored_couplings = 400'000'000;
  /// Called now and then, from one thread at a time (at most about ten times a second), and once at the end.
  std::function<void(const RadiosityProgress&)> progress;
};

/// The solution: per patch, total received irradiance and its direct part (RGB, the lights' intensity units /
/// area; an emitter's own emission is in Patch::emitted, not here). A patch leaves with exitance
/// albedo * irradiance + emitted.
struct RadiositySolution {
  std::vector<Patch> patches;
  std::vector<glm::vec3> irradiance;
  std::vector<glm::vec3> direct;
  float patch_size = 0.0f;
  int shots = 0;           ///< progressive shots (max_shots counts these)
  int emitter_shots = 0;   ///< the emitting patches' first shots of their emission, part of direct light
  bool converged = false;  ///< unshot fraction below the tolerance
  /// Every pair's coupling estimated once and kept (RadiosityOptions::max_stored_couplings; not when max_shots is 0).
  bool stored_couplings = false;
  /// Summed over channels: light_power() of every punctual light plus, over the emitting patches, emitted
  /// exitance times exposed area.
  double emitted_power = 0.0;
  double unshot_power = 0.0;  ///< what was left unshot (summed over channels)
  double unshot_fraction = 0.0;
  double seconds = 0.0;
  std::uint64_t rays = 0;
};

/// Patches `scene`, shoots its punctual lights and the emission of its emissive patches, then refines
/// progressively until the tolerance or max_shots. Multithreaded (OpenMP) over the receiving patches. Throws
/// UsageError on bad options or a scene with neither punctual lights nor emissive surfaces, SceneError on one
/// without triangles.
RadiositySolution solve_radiosity(const Scene& scene, const RadiosityOptions& options);

}  // namespace irvol
