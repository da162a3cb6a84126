// Progressive radiosity: patches, the analytic point-to-triangle terms, and the shooting loop. The estimators
// are described in irvol/radiosity.hpp.
#include "irvol/radiosity.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <string>

#include <glm/geometric.hpp>

#include "cl/clock.hpp"
#include "irvol/error.hpp"

namespace irvol {

namespace {

constexpr double kPi = 3.14159265358979323846;

glm::dvec3 to_double(const glm::vec3& v) { return glm::dvec3(v); }

Patch make_patch(const glm::vec3& a, const glm::vec3& b, const glm::vec3& c, const Material& material,
                 std::uint32_t triangle, std::uint32_t divisions, bool back) {
  Patch p;
  p.vertices = {a, b, c};
  p.centre = (a + b + c) / 3.0f;
  const glm::dvec3 cross = glm::cross(to_double(b) - to_double(a), to_double(c) - to_double(a));
  const double length = glm::length(cross);
  p.area = static_cast<float>(0.5 * length);
  p.normal = length > 0.0 ? glm::vec3(cross / length) : glm::vec3(0.0f);
  p.albedo = material.base_color;
  p.emitted = material.emission * static_cast<float>(kPi);
  p.triangle = triangle;
  p.divisions = divisions;
  p.back = back;
  p.exposed_area = p.area;
  p.exposed_centre = p.centre;
  return p;
}

/// Light still to be shot from a patch, summed over channels: unshot radiosity (exitance) times area.
double unshot_power(const glm::dvec3& unshot_exitance, float area) {
  return (unshot_exitance.x + unshot_exitance.y + unshot_exitance.z) * static_cast<double>(area);
}

/// Offsets a point off its surface along the normal so that its own triangle never blocks a ray from it.
glm::vec3 lift(const glm::vec3& point, const glm::vec3& normal, float epsilon) { return point + normal * epsilon; }

/// Calls emit(p, q, r) for the n x n similar pieces of triangle (a, b, c), wound as it is, in the layout
/// PatchLocator assumes: row i (along b - a) after row i - 1, and in each row the upright piece j, then the
/// inverted piece beside it where there is one.
template <typename Emit>
void for_each_similar_piece(const glm::vec3& a, const glm::vec3& b, const glm::vec3& c, std::uint32_t n, Emit&& emit) {
  const glm::vec3 e1 = b - a, e2 = c - a;
  const float inv = 1.0f / static_cast<float>(n);
  auto at = [&](std::uint32_t i, std::uint32_t j) {
    return a + e1 * (static_cast<float>(i) * inv) + e2 * (static_cast<float>(j) * inv);
  };
  for (std::uint32_t i = 0; i < n; ++i) {
    for (std::uint32_t j = 0; i + j < n; ++j) {
      emit(at(i, j), at(i + 1, j), at(i, j + 1));
      if (i + j + 2 <= n) emit(at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
    }
  }
}

/// One of a patch's k x k similar sub-triangles: its corners, its centroid lifted off the surface (the
/// sample point rays go to and from), and whether that point lies inside closed geometry.
struct SubTriangle {
  std::array<glm::vec3, 3> corners;
  glm::vec3 sample{0.0f};
  bool buried = false;
};

/// The k x k similar sub-triangles of a patch, each with its sample point (its centroid).
std::vector<SubTriangle> sub_triangles(const Patch& patch, int k, float epsilon) {
  std::vector<SubTriangle> subs;
  subs.reserve(static_cast<std::size_t>(k) * static_cast<std::size_t>(k));
  for_each_similar_piece(patch.vertices[0], patch.vertices[1], patch.vertices[2], static_cast<std::uint32_t>(k),
                         [&](const glm::vec3& p, const glm::vec3& q, const glm::vec3& r) {
                           SubTriangle sub;
                           sub.corners = {p, q, r};
                           sub.sample = lift((p + q + r) / 3.0f, patch.normal, epsilon);
                           subs.push_back(sub);
                         });
  return subs;
}

/// F(from -> to) by the estimator of irvol/radiosity.hpp: the mean over the shooter's exposed samples x of
/// the exact form factor of `to` from x, times visibility. Visibility is one ray per sub-triangle q of `to`
/// (from a shooter sample, in turn). When all agree the whole triangle's exact value is used; when some are
/// blocked, each sub-triangle's exact value counts only where its ray arrives.
double form_factor_from_samples(const Patch& from, const std::vector<SubTriangle>& from_subs, const Patch& to,
                                const std::vector<SubTriangle>& to_subs, const RayCaster* caster) {
  constexpr std::size_t kMaxSubs = 256;  // k <= 16
  const glm::vec3* shooters[kMaxSubs];
  double whole[kMaxSubs];
  std::size_t count = 0;
  double sum = 0.0;
  for (const SubTriangle& sub : from_subs) {
    if (sub.buried) continue;
    shooters[count] = &sub.sample;
    whole[count] = point_to_triangle_form_factor(sub.sample, from.normal, to.vertices);
    sum += whole[count];
    ++count;
  }
  if (count == 0 || sum <= 0.0) return 0.0;
  if (!caster) return sum / static_cast<double>(count);

  bool visible[kMaxSubs];
  std::size_t seen = 0;
  for (std::size_t q = 0; q < to_subs.size(); ++q) {
    visible[q] = !to_subs[q].buried && !caster->occluded(*shooters[q % count], to_subs[q].sample);
    seen += visible[q] ? 1 : 0;
  }
  if (seen == 0) return 0.0;
  if (seen == to_subs.size()) return sum / static_cast<double>(count);
  double partial = 0.0;
  for (std::size_t m = 0; m < count; ++m) {
    for (std::size_t q = 0; q < to_subs.size(); ++q) {
      if (visible[q]) partial += point_to_triangle_form_factor(*shooters[m], from.normal, to_subs[q].corners);
    }
  }
  return partial / static_cast<double>(count);
}

/// The exposed share of a patch's area: the share of its sub-triangles that are not buried.
double exposed_share(const std::vector<SubTriangle>& subs) {
  std::size_t kept = 0;
  for (const SubTriangle& sub : subs) kept += sub.buried ? 0 : 1;
  return static_cast<double>(kept) / static_cast<double>(subs.size());
}

/// A light's cone falloff and range window at a point, without the inverse square: incident_light() of the
/// light with unit colour, times d^2. Exactly 1 for a point light without range.
float light_shape(const Light& light, const glm::vec3& point) {
  Light unit = light;
  unit.color = glm::vec3(1.0f);
  const IncidentLight in = incident_light(unit, point);
  return in.irradiance.x * in.distance * in.distance;
}

/// Mean irradiance over the exposed part of a patch from a punctual light (the estimators of
/// irvol/radiosity.hpp). Positional lights: I times the solid angle of what the light reaches (the whole patch,
/// or the sub-triangles whose rays arrive, each weighted by the light's shape there) over the exposed area.
/// Directional: E cos times the share of exposed sub-triangles that see the sky.
glm::dvec3 direct_from_samples(const Patch& patch, const std::vector<SubTriangle>& subs, const Light& light,
                               const RayCaster* caster) {
  if (patch.area <= 0.0f) return glm::dvec3(0.0);
  const double exposed_area = static_cast<double>(patch.area) * exposed_share(subs);
  if (exposed_area <= 0.0) return glm::dvec3(0.0);
  constexpr std::size_t kMaxSubs = 256;  // k <= 16
  bool visible[kMaxSubs];
  std::size_t seen = 0;

  if (light.type == LightType::Directional) {
    const glm::vec3 to_light = -light.direction;
    const double cosine = glm::dot(patch.normal, to_light);
    if (!(cosine > 0.0)) return glm::dvec3(0.0);
    std::size_t kept = 0;
    for (std::size_t q = 0; q < subs.size(); ++q) {
      if (subs[q].buried) continue;
      ++kept;
      if (caster) {
        // Long enough to leave the scene's box from anywhere inside it.
        const Bounds& b = caster->bounds();
        const float length = glm::length(subs[q].sample - (b.lo + b.hi) * 0.5f) + glm::length(b.extent()) + 1.0f;
        if (caster->occluded(subs[q].sample, subs[q].sample + to_light * length, 1e-5f)) continue;
      }
      ++seen;
    }
    return to_double(light.color) * (cosine * static_cast<double>(seen) / static_cast<double>(kept));
  }

  if (glm::dot(patch.normal, light.position - patch.centre) <= 0.0f) return glm::dvec3(0.0);
  const bool uniform = light.type == LightType::Point && !(light.range > 0.0f);
  float shape[kMaxSubs];
  for (std::size_t q = 0; q < subs.size(); ++q) {
    shape[q] = uniform ? 1.0f : light_shape(light, subs[q].sample);
    // No ray where the light gives nothing anyway (outside a spot's cone, beyond the range).
    visible[q] = !subs[q].buried && shape[q] > 0.0f && (!caster || !caster->occluded(light.position, subs[q].sample));
    seen += visible[q] ? 1 : 0;
  }
  if (seen == 0) return glm::dvec3(0.0);
  double omega = 0.0;
  if (uniform && seen == subs.size()) {
    omega = triangle_solid_angle(light.position, patch.vertices[0], patch.vertices[1], patch.vertices[2]);
  } else {
    for (std::size_t q = 0; q < subs.size(); ++q) {
      if (visible[q]) {
        omega +=
            shape[q] * triangle_solid_angle(light.position, subs[q].corners[0], subs[q].corners[1], subs[q].corners[2]);
      }
    }
  }
  return to_double(light.color) * (omega / exposed_area);
}

/// True when most of five rays from `sample` (along `normal`, and tilted 60 degrees from it towards four
/// sides) first meet the back of a one-sided triangle: the sample lies inside closed geometry (a double-sided
/// triangle has no back, so it closes nothing). One ray is not enough:
/// where two closed meshes touch (a wall standing on a floor slab, under a ceiling slab) the ray along the
/// normal meets two coincident faces at the same distance, the front of one and the back of the other, and
/// either may be reported.
/// The five probe directions of buried() and patches_facing_thin_gaps(): `normal`, and tilted 60 degrees from it
/// towards four sides.
std::array<glm::vec3, 5> probe_directions(const glm::vec3& normal) {
  const glm::vec3 helper = std::fabs(normal.x) < 0.9f ? glm::vec3(1, 0, 0) : glm::vec3(0, 1, 0);
  const glm::vec3 t1 = glm::normalize(glm::cross(normal, helper));
  const glm::vec3 t2 = glm::cross(normal, t1);
  const float c = 0.5f, s = 0.8660254f;  // cos and sin of 60 degrees
  return {normal, normal * c + t1 * s, normal * c - t1 * s, normal * c + t2 * s, normal * c - t2 * s};
}

bool buried(const Scene& scene, const RayCaster& caster, const glm::vec3& sample, const glm::vec3& normal) {
  const std::array<glm::vec3, 5> directions = probe_directions(normal);
  int back = 0;
  for (const glm::vec3& d : directions) {
    const RayCaster::Hit hit = caster.intersect(sample, d);
    if (hit.triangle < 0) continue;
    const auto t = static_cast<std::size_t>(hit.triangle);
    if (scene.materials[scene.triangle_material[t]].double_sided) continue;
    const glm::vec3 a = scene.positions[scene.indices[3 * t]];
    const glm::vec3 face =
        glm::cross(scene.positions[scene.indices[3 * t + 1]] - a, scene.positions[scene.indices[3 * t + 2]] - a);
    if (glm::dot(face, d) > 0.0f) ++back;
  }
  return back >= 3;
}

}  // namespace

std::vector<bool> patches_facing_thin_gaps(const std::vector<Patch>& patches, const RayCaster& caster, float gap) {
  std::vector<bool> out(patches.size(), false);
  for (std::size_t p = 0; p < patches.size(); ++p) {
    const Patch& patch = patches[p];
    if (!(patch.exposed_area > 0.0f)) continue;
    const glm::vec3& n = patch.normal;
    const std::array<glm::vec3, 5> directions = probe_directions(n);
    // Its centre and three points towards its corners: a patch over the edge of the gap counts too.
    const glm::vec3 points[4] = {patch.exposed_centre, patch.centre + 0.6f * (patch.vertices[0] - patch.centre),
                                 patch.centre + 0.6f * (patch.vertices[1] - patch.centre),
                                 patch.centre + 0.6f * (patch.vertices[2] - patch.centre)};
    for (const glm::vec3& point : points) {
      int near = 0;
      for (const glm::vec3& d : directions) {
        // Started a hair off the patch, so that its own triangle is not met.
        const RayCaster::Hit hit = caster.intersect(point + n * (1e-3f * gap), d);
        if (hit.triangle >= 0 && hit.distance < gap) ++near;
      }
      if (near >= 3) out[p] = true;
    }
  }
  return out;
}

std::vector<Patch> make_patches(const Scene& scene, float patch_size, std::size_t max_patches) {
  if (!(patch_size > 0.0f) || !std::isfinite(patch_size)) {
    throw UsageError("--patch-size " + std::to_string(patch_size) + ": expected a positive length in world units");
  }
  const std::size_t triangles = scene.triangle_count();
  std::vector<std::uint32_t> divisions(triangles, 0);
  double total = 0.0;
  for (std::size_t t = 0; t < triangles; ++t) {
    const glm::dvec3 a = to_double(scene.positions[scene.indices[3 * t]]);
    const glm::dvec3 b = to_double(scene.positions[scene.indices[3 * t + 1]]);
    const glm::dvec3 c = to_double(scene.positions[scene.indices[3 * t + 2]]);
    if (glm::length(glm::cross(b - a, c - a)) <= 0.0) continue;  // degenerate: no area to light
    const double longest = std::max({glm::length(b - a), glm::length(c - b), glm::length(a - c)});
    const double n = std::max(1.0, std::ceil(longest / static_cast<double>(patch_size)));
    total += n * n * (scene.materials[scene.triangle_material[t]].double_sided ? 2.0 : 1.0);
    if (total > static_cast<double>(max_patches)) {
      throw UsageError("--patch-size " + std::to_string(patch_size) + " cuts " + scene.name + " into more than " +
                       std::to_string(max_patches) + " patches; give a larger patch size");
    }
    divisions[t] = static_cast<std::uint32_t>(n);
  }
  std::vector<Patch> patches;
  patches.reserve(static_cast<std::size_t>(total));
  for (std::size_t t = 0; t < triangles; ++t) {
    const std::uint32_t n = divisions[t];
    if (n == 0) continue;
    const Material& material = scene.materials[scene.triangle_material[t]];
    const auto triangle = static_cast<std::uint32_t>(t);
    const glm::vec3& a = scene.positions[scene.indices[3 * t]];
    const glm::vec3& b = scene.positions[scene.indices[3 * t + 1]];
    const glm::vec3& c = scene.positions[scene.indices[3 * t + 2]];
    for_each_similar_piece(a, b, c, n, [&](const glm::vec3& p, const glm::vec3& q, const glm::vec3& r) {
      patches.push_back(make_patch(p, q, r, material, triangle, n, false));
    });
    if (!material.double_sided) continue;
    // The back side: the same pieces in the same order, wound the other way.
    for_each_similar_piece(a, b, c, n, [&](const glm::vec3& p, const glm::vec3& q, const glm::vec3& r) {
      patches.push_back(make_patch(p, r, q, material, triangle, n, true));
    });
  }
  return patches;
}

PatchLocator::PatchLocator(const std::vector<Patch>& patches) {
  for (std::size_t p = 0; p < patches.size(); ++p) {
    const std::uint32_t t = patches[p].triangle;
    if (t >= first_.size()) {
      first_.resize(t + 1, -1);
      divisions_.resize(t + 1, 0);
      two_sided_.resize(t + 1, false);
    }
    if (first_[t] < 0) {
      first_[t] = static_cast<std::int64_t>(p);
      divisions_[t] = patches[p].divisions;
    }
    if (patches[p].back) two_sided_[t] = true;
  }
}

std::int64_t PatchLocator::find(std::int64_t triangle, float u, float v, bool back) const {
  if (triangle < 0 || triangle >= static_cast<std::int64_t>(first_.size()) || first_[triangle] < 0) return -1;
  if (back && !two_sided_[static_cast<std::size_t>(triangle)]) return -1;
  const auto n = static_cast<std::int64_t>(divisions_[triangle]);
  const float su = std::clamp(u, 0.0f, 1.0f) * static_cast<float>(n);
  const float sv = std::clamp(v, 0.0f, 1.0f) * static_cast<float>(n);
  std::int64_t i = std::min(static_cast<std::int64_t>(su), n - 1);
  std::int64_t j = std::min(static_cast<std::int64_t>(sv), n - 1 - i);
  j = std::max<std::int64_t>(j, 0);
  const bool inverted = i + j + 1 < n && (su - static_cast<float>(i)) + (sv - static_cast<float>(j)) > 1.0f;
  return first_[triangle] + (back ? n * n : 0) + 2 * n * i - i * i + 2 * j + (inverted ? 1 : 0);
}

double triangle_solid_angle(const glm::vec3& point, const glm::vec3& a, const glm::vec3& b, const glm::vec3& c) {
  const glm::dvec3 ra = to_double(a) - to_double(point);
  const glm::dvec3 rb = to_double(b) - to_double(point);
  const glm::dvec3 rc = to_double(c) - to_double(point);
  const double la = glm::length(ra), lb = glm::length(rb), lc = glm::length(rc);
  const double numerator = std::fabs(glm::dot(ra, glm::cross(rb, rc)));
  const double denominator = la * lb * lc + glm::dot(ra, rb) * lc + glm::dot(ra, rc) * lb + glm::dot(rb, rc) * la;
  return 2.0 * std::atan2(numerator, denominator);
}

double point_to_triangle_form_factor(const glm::vec3& point, const glm::vec3& normal,
                                     const std::array<glm::vec3, 3>& triangle) {
  const glm::dvec3 p = to_double(point);
  const glm::dvec3 n = to_double(normal);
  const glm::dvec3 t0 = to_double(triangle[0]) - p;
  const glm::dvec3 t1 = to_double(triangle[1]) - p;
  const glm::dvec3 t2 = to_double(triangle[2]) - p;
  // The receiver's front side must face the point.
  if (glm::dot(glm::cross(t1 - t0, t2 - t0), -t0) <= 0.0) return 0.0;

  // Clip to the half-space in front of the point's tangent plane (Sutherland-Hodgman, one plane).
  const glm::dvec3 corners[3] = {t0, t1, t2};
  glm::dvec3 polygon[4];
  int count = 0;
  for (int e = 0; e < 3; ++e) {
    const glm::dvec3& current = corners[e];
    const glm::dvec3& next = corners[(e + 1) % 3];
    const double dc = glm::dot(n, current);
    const double dn = glm::dot(n, next);
    if (dc >= 0.0) polygon[count++] = current;
    if ((dc > 0.0 && dn < 0.0) || (dc < 0.0 && dn > 0.0)) {
      polygon[count++] = current + (next - current) * (dc / (dc - dn));
    }
  }
  if (count < 3) return 0.0;

  // Lambert's contour integral: F = 1/(2 pi) * sum over edges of angle(a, b) * (n . unit(a x b)).
  double sum = 0.0;
  for (int e = 0; e < count; ++e) {
    const glm::dvec3& a = polygon[e];
    const glm::dvec3& b = polygon[(e + 1) % count];
    const double la = glm::length(a), lb = glm::length(b);
    if (la <= 0.0 || lb <= 0.0) continue;
    const glm::dvec3 cross = glm::cross(a, b);
    const double lcross = glm::length(cross);
    if (lcross <= 1e-300) continue;
    const double angle = std::atan2(lcross, glm::dot(a, b));
    sum += angle * glm::dot(n, cross) / lcross;
  }
  return std::min(1.0, std::fabs(sum) / (2.0 * kPi));
}

double estimate_form_factor(const Patch& from, const Patch& to, int k, const RayCaster* caster) {
  if (k < 1 || k > 16) throw UsageError("samples per side " + std::to_string(k) + ": expected 1 to 16");
  const float epsilon = 1e-5f * std::sqrt(std::max(from.area, to.area));
  return form_factor_from_samples(from, sub_triangles(from, k, epsilon), to, sub_triangles(to, k, epsilon), caster);
}

glm::vec3 direct_irradiance(const Patch& patch, const Light& light, int k, const RayCaster* caster) {
  if (k < 1 || k > 16) throw UsageError("samples per side " + std::to_string(k) + ": expected 1 to 16");
  const float epsilon = 1e-5f * std::sqrt(patch.area);
  return glm::vec3(direct_from_samples(patch, sub_triangles(patch, k, epsilon), light, caster));
}

glm::vec3 direct_irradiance(const Patch& patch, const glm::vec3& position, const glm::vec3& intensity, int k,
                            const RayCaster* caster) {
  Light light;
  light.position = position;
  light.color = intensity;
  return direct_irradiance(patch, light, k, caster);
}

double light_power(const Light& light, const Bounds& bounds) {
  const double sum = static_cast<double>(light.color.x) + light.color.y + light.color.z;
  switch (light.type) {
    case LightType::Point:
      return 4.0 * kPi * sum;
    case LightType::Spot: {
      // 2 pi I times the integral over mu = cos(angle to the axis) of t(mu)^2, t rising linearly from 0 at
      // cos(outer) to 1 over D (incident_light's falloff; D at least 1e-3), then 1 up to mu = 1.
      const double cos_outer = std::cos(light.outer_cone);
      const double ramp = std::max(1e-3, static_cast<double>(std::cos(light.inner_cone)) - cos_outer);
      const double integral = cos_outer + ramp <= 1.0 ? 1.0 - cos_outer - ramp + ramp / 3.0
                                                      : std::pow(1.0 - cos_outer, 3.0) / (3.0 * ramp * ramp);
      return 2.0 * kPi * sum * integral;
    }
    case LightType::Directional: {
      const glm::dvec3 e(bounds.extent());
      const glm::dvec3 d = glm::abs(glm::dvec3(light.direction));
      return sum * (e.y * e.z * d.x + e.z * e.x * d.y + e.x * e.y * d.z);
    }
    case LightType::Emitter:
      return kPi * sum;
  }
  return 0.0;
}

RadiositySolution solve_radiosity(const Scene& scene, const RadiosityOptions& options) {
  const auto started = std::chrono::steady_clock::now();
  if (scene.triangle_count() == 0) throw SceneError(scene.name + ": the scene has no triangles to light");
  if (scene.lights.empty() && !has_emissive_surfaces(scene)) {
    throw UsageError(scene.name + " has no lights and no emissive surfaces; radiosity needs one (--light x,y,z,r,g,b)");
  }
  if (!(options.tolerance > 0.0) || !(options.tolerance < 1.0)) {
    throw UsageError("--tolerance " + std::to_string(options.tolerance) + ": expected a fraction in (0, 1)");
  }
  if (options.max_shots < 0) throw UsageError("--max-shots " + std::to_string(options.max_shots) + ": expected >= 0");
  if (options.samples_per_side < 1 || options.samples_per_side > 16) {
    throw UsageError("--samples " + std::to_string(options.samples_per_side) + ": expected 1 to 16 per side");
  }
  const Bounds bounds = scene.bounds();
  const float extent = std::max({bounds.extent().x, bounds.extent().y, bounds.extent().z});
  RadiositySolution solution;
  solution.patch_size = options.patch_size > 0.0f ? options.patch_size : extent / 12.0f;
  solution.patches = make_patches(scene, solution.patch_size, options.max_patches);
  const std::vector<Patch>& patches = solution.patches;
  const auto count = static_cast<std::int64_t>(patches.size());
  if (count == 0) throw SceneError(scene.name + ": every triangle is degenerate; nothing to light");

  const RayCaster caster(scene);
  // Lift sample points off their surfaces by a distance far above float rounding at the scene's size.
  const float epsilon = 1e-5f * std::max(extent, 1e-30f);
  const int k = options.samples_per_side;
  std::vector<std::vector<SubTriangle>> samples(patches.size());
  std::vector<Patch>& mutable_patches = solution.patches;
#pragma omp parallel for schedule(dynamic, 64)
  for (std::int64_t p = 0; p < count; ++p) {
    Patch& patch = mutable_patches[static_cast<std::size_t>(p)];
    samples[p] = sub_triangles(patch, k, epsilon);
    glm::vec3 centre(0.0f);
    int kept = 0;
    for (SubTriangle& sub : samples[p]) {
      sub.buried = buried(scene, caster, sub.sample, patch.normal);
      if (sub.buried) continue;
      centre += sub.sample - patch.normal * epsilon;
      ++kept;
    }
    patch.exposed_area = static_cast<float>(patch.area * exposed_share(samples[p]));
    patch.exposed_centre = kept > 0 ? centre / static_cast<float>(kept) : patch.centre;
  }

  // Punctual lights first.
  std::vector<glm::dvec3> irradiance(patches.size(), glm::dvec3(0.0));
#pragma omp parallel for schedule(dynamic, 64)
  for (std::int64_t p = 0; p < count; ++p) {
    if (patches[p].exposed_area <= 0.0f) continue;
    for (const Light& light : scene.lights) {
      irradiance[p] += direct_from_samples(patches[p], samples[p], light, &caster);
    }
  }
  for (const Light& light : scene.lights) solution.emitted_power += light_power(light, bounds);
  std::vector<std::int64_t> emitters;
  for (std::int64_t p = 0; p < count; ++p) {
    const Patch& patch = patches[p];
    if (patch.exposed_area <= 0.0f || !(patch.emitted.x > 0.0f || patch.emitted.y > 0.0f || patch.emitted.z > 0.0f))
      continue;
    emitters.push_back(p);
    solution.emitted_power += unshot_power(to_double(patch.emitted), patch.exposed_area);
  }

  // Shoots exitance `exitance` from patch `shooter` into `received` (irradiance per receiver).
  std::vector<glm::dvec3> received(patches.size());
  auto shoot = [&](std::int64_t shooter, const glm::dvec3& exitance) {
    const Patch& from = patches[shooter];
    const double shooter_area = from.exposed_area;
#pragma omp parallel for schedule(dynamic, 64)
    for (std::int64_t j = 0; j < count; ++j) {
      received[j] = glm::dvec3(0.0);
      if (j == shooter || patches[j].exposed_area <= 0.0f) continue;
      const double f = form_factor_from_samples(from, samples[shooter], patches[j], samples[j], &caster);
      if (f <= 0.0) continue;
      // Power leaving the shooter towards j, spread over j's exposed area: Delta E_j = Delta B_i A_i F_ij / A_j
      // (f reaches buried sub-triangles of j never, so it is towards j's exposed part).
      received[j] = exitance * (shooter_area * f / static_cast<double>(patches[j].exposed_area));
    }
  };

  auto last_report = std::chrono::steady_clock::now();
  auto report = [&](double fraction) {
    if (options.progress && seconds_since(last_report) > 0.1) {
      options.progress({solution.shots, fraction, seconds_since(started), false});
      last_report = std::chrono::steady_clock::now();
    }
  };

  // Emitting patches shoot their emission once: direct light, like the punctual lights'. What they reflect
  // (from the lights, or from each other) goes the progressive way.
  double emission_left = 0.0;
  for (std::int64_t e : emitters) emission_left += unshot_power(to_double(patches[e].emitted), patches[e].exposed_area);
  for (std::int64_t e : emitters) {
    shoot(e, to_double(patches[e].emitted));
    for (std::int64_t j = 0; j < count; ++j) irradiance[j] += received[j];
    ++solution.emitter_shots;
    emission_left -= unshot_power(to_double(patches[e].emitted), patches[e].exposed_area);
    if (solution.emitted_power > 0.0) report(std::max(0.0, emission_left) / solution.emitted_power);
  }
  solution.direct.resize(patches.size());
  std::vector<glm::dvec3> unshot(patches.size());
  for (std::size_t p = 0; p < patches.size(); ++p) {
    solution.direct[p] = glm::vec3(irradiance[p]);
    unshot[p] = irradiance[p] * to_double(patches[p].albedo);
  }

  // Progressive refinement: shoot from the patch with the most unshot power until little is left.
  for (;;) {
    double total = 0.0, best = -1.0;
    std::int64_t shooter = -1;
    for (std::int64_t p = 0; p < count; ++p) {
      const double power = unshot_power(unshot[p], patches[p].exposed_area);
      total += power;
      if (power > best) {
        best = power;
        shooter = p;
      }
    }
    solution.unshot_power = total;
    solution.unshot_fraction = solution.emitted_power > 0.0 ? total / solution.emitted_power : 0.0;
    solution.converged = solution.unshot_fraction < options.tolerance;
    report(solution.unshot_fraction);
    if (solution.converged || solution.shots >= options.max_shots || best <= 0.0) break;

    const glm::dvec3 exitance = unshot[shooter];
    unshot[shooter] = glm::dvec3(0.0);
    shoot(shooter, exitance);
    for (std::int64_t j = 0; j < count; ++j) {
      irradiance[j] += received[j];
      unshot[j] += received[j] * to_double(patches[j].albedo);
    }
    ++solution.shots;
  }

  solution.irradiance.resize(patches.size());
  for (std::size_t p = 0; p < patches.size(); ++p) solution.irradiance[p] = glm::vec3(irradiance[p]);
  solution.seconds = seconds_since(started);
  solution.rays = caster.rays();
  if (options.progress) options.progress({solution.shots, solution.unshot_fraction, solution.seconds, true});
  return solution;
}

}  // namespace irvol
