// Progressive radiosity: patches, the analytic point-to-triangle terms, and the shooting loop. The estimators
// are described in irvol/radiosity.hpp.
#include "irvol/radiosity.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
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

/// One of a patch's k x k similar sub-triangles: its corners, the sample point rays go to and from (lifted off the
/// surface), and the share of it outside closed geometry.
struct SubTriangle {
  std::array<glm::vec3, 3> corners;
  glm::vec3 sample{0.0f};  ///< its centroid, or where partly buried the centroid of its exposed probe points
  float exposed = 1.0f;    ///< the share of its kExposureProbes x kExposureProbes probe points outside closed geometry
  bool buried = false;     ///< exposed == 0
  std::uint32_t exposed_pieces = ~0u;  ///< bit i: probe piece i (for_each_similar_piece's order) is outside
};

/// Per side of a sub-triangle, the probe points of its exposed share: a sub-triangle across the foot of a wall is
/// only partly a surface, and counting it whole or not at all gains or loses light at every such foot.
constexpr std::uint32_t kExposureProbes = 3;

/// The sum of `term(a, b, c)` over the exposed probe pieces of a sub-triangle (its whole triangle where whole): the
/// part outside closed geometry, so that a term clipped by a wall's own plane is not cut down a second time.
template <typename Term>
double over_exposed_part(const SubTriangle& sub, Term&& term) {
  if (sub.exposed == 1.0f) return term(sub.corners[0], sub.corners[1], sub.corners[2]);
  double sum = 0.0;
  std::uint32_t piece = 0;
  for_each_similar_piece(sub.corners[0], sub.corners[1], sub.corners[2], kExposureProbes,
                         [&](const glm::vec3& a, const glm::vec3& b, const glm::vec3& c) {
                           if (sub.exposed_pieces & (1u << piece)) sum += term(a, b, c);
                           ++piece;
                         });
  return sum;
}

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
  double weight[kMaxSubs];
  double weights = 0.0;
  for (const SubTriangle& sub : from_subs) {
    if (sub.buried) continue;
    shooters[count] = &sub.sample;
    weight[count] = static_cast<double>(sub.exposed);
    whole[count] = point_to_triangle_form_factor(sub.sample, from.normal, to.vertices);
    sum += weight[count] * whole[count];
    weights += weight[count];
    ++count;
  }
  if (count == 0 || sum <= 0.0) return 0.0;
  if (!caster) return sum / weights;

  bool visible[kMaxSubs];
  std::size_t seen = 0;
  bool whole_exposed = true;
  for (std::size_t q = 0; q < to_subs.size(); ++q) {
    visible[q] = !to_subs[q].buried && !caster->occluded(*shooters[q % count], to_subs[q].sample);
    seen += visible[q] ? 1 : 0;
    whole_exposed = whole_exposed && to_subs[q].exposed == 1.0f;
  }
  if (seen == 0) return 0.0;
  if (seen == to_subs.size() && whole_exposed) return sum / weights;
  double partial = 0.0;
  for (std::size_t m = 0; m < count; ++m) {
    for (std::size_t q = 0; q < to_subs.size(); ++q) {
      if (visible[q]) {
        partial +=
            weight[m] * over_exposed_part(to_subs[q], [&](const glm::vec3& a, const glm::vec3& b, const glm::vec3& c) {
              return point_to_triangle_form_factor(*shooters[m], from.normal, {a, b, c});
            });
      }
    }
  }
  return partial / weights;
}

/// The coupling of exposed patch i to j, G_ij = A_i F_ij: the power j receives per unit exitance of i, by
/// form_factor_from_samples() over i's samples. Each shooter's couplings come from its own samples, whose exact
/// form factors cover its hemisphere once, so that in a closed scene a shot hands on all of its power.
double coupling(const std::vector<Patch>& patches, const std::vector<std::vector<SubTriangle>>& samples, std::int64_t i,
                std::int64_t j, const RayCaster& caster) {
  const double f = form_factor_from_samples(patches[i], samples[i], patches[j], samples[j], &caster);
  return f > 0.0 ? static_cast<double>(patches[i].exposed_area) * f : 0.0;
}

/// A shooter's nonzero couplings, by receiver.
struct Coupling {
  std::uint32_t receiver;
  float value;
};

/// Every exposed patch's nonzero couplings (rows of patches without exposed area stay empty), estimated in
/// parallel; gives up (nullopt) as soon as they exceed `limit` in all. `progress(share)` is called now and then
/// with the share of rows done.
template <typename Progress>
std::optional<std::vector<std::vector<Coupling>>> estimate_couplings(
    const std::vector<Patch>& patches, const std::vector<std::vector<SubTriangle>>& samples,
    const std::vector<std::int64_t>& exposed, const RayCaster& caster, std::size_t limit, Progress&& progress) {
  const auto m = static_cast<std::int64_t>(exposed.size());
  std::vector<std::vector<Coupling>> rows(patches.size());
  std::size_t rows_done = 0;  // under the critical section
  std::size_t entries = 0;    // the same
  bool over_limit = false;    // the same; read atomically to skip work once set
#pragma omp parallel for schedule(dynamic, 8)
  for (std::int64_t a = 0; a < m; ++a) {
    bool give_up = false;
#pragma omp atomic read
    give_up = over_limit;
    if (give_up) continue;
    const std::int64_t i = exposed[a];
    std::vector<Coupling>& row = rows[i];
    for (std::int64_t j : exposed) {
      if (j == i) continue;
      const double g = coupling(patches, samples, i, j, caster);
      if (g > 0.0) row.push_back({static_cast<std::uint32_t>(j), static_cast<float>(g)});
    }
    row.shrink_to_fit();
#pragma omp critical(irvol_radiosity_couplings)
    {
      ++rows_done;
      entries += row.size();
      if (entries > limit) {
#pragma omp atomic write
        over_limit = true;
      }
      progress(static_cast<double>(rows_done) / static_cast<double>(m));
    }
  }
  if (over_limit) return std::nullopt;
  return rows;
}

/// Per patch a value (its unshot power), and which patch holds the largest: a binary tree of maxima over the
/// patches, the lowest index winning ties (as a scan in order would).
class MostUnshot {
 public:
  explicit MostUnshot(std::size_t count) {
    while (leaves_ < count) leaves_ *= 2;
    value_.assign(2 * leaves_, -1.0);
    index_.assign(2 * leaves_, 0);
    for (std::size_t i = 0; i < leaves_; ++i) index_[leaves_ + i] = static_cast<std::int64_t>(i);
    for (std::size_t n = leaves_ - 1; n >= 1; --n) pull(n);
  }
  void set(std::int64_t patch, double v) {
    std::size_t n = leaves_ + static_cast<std::size_t>(patch);
    value_[n] = v;
    for (n /= 2; n >= 1; n /= 2) pull(n);
  }
  /// Sets many values: one by one, or all leaves and then every node where that is cheaper (dense rows).
  template <typename Value>
  void set_all(const std::vector<std::int64_t>& patches, Value&& value_of) {
    std::size_t depth = 0;
    for (std::size_t l = leaves_; l > 1; l /= 2) ++depth;
    if (patches.size() * depth < leaves_) {
      for (std::int64_t p : patches) set(p, value_of(p));
      return;
    }
    for (std::int64_t p : patches) value_[leaves_ + static_cast<std::size_t>(p)] = value_of(p);
    for (std::size_t n = leaves_ - 1; n >= 1; --n) pull(n);
  }
  double value(std::int64_t patch) const { return value_[leaves_ + static_cast<std::size_t>(patch)]; }
  std::int64_t largest() const { return index_[1]; }

 private:
  void pull(std::size_t n) {
    const std::size_t from = value_[2 * n] >= value_[2 * n + 1] ? 2 * n : 2 * n + 1;
    value_[n] = value_[from];
    index_[n] = index_[from];
  }
  std::size_t leaves_ = 1;
  std::vector<double> value_;
  std::vector<std::int64_t> index_;
};

/// The exposed share of a patch's area: the mean of its sub-triangles' (they have equal areas).
double exposed_share(const std::vector<SubTriangle>& subs) {
  double exposed = 0.0;
  for (const SubTriangle& sub : subs) exposed += static_cast<double>(sub.exposed);
  return exposed / static_cast<double>(subs.size());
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
    double kept = 0.0, lit = 0.0;
    for (std::size_t q = 0; q < subs.size(); ++q) {
      if (subs[q].buried) continue;
      kept += static_cast<double>(subs[q].exposed);
      if (caster) {
        // Long enough to leave the scene's box from anywhere inside it.
        const Bounds& b = caster->bounds();
        const float length = glm::length(subs[q].sample - (b.lo + b.hi) * 0.5f) + glm::length(b.extent()) + 1.0f;
        if (caster->occluded(subs[q].sample, subs[q].sample + to_light * length, 1e-5f)) continue;
      }
      lit += static_cast<double>(subs[q].exposed);
    }
    return to_double(light.color) * (cosine * lit / kept);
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
  bool whole_exposed = true;
  for (const SubTriangle& sub : subs) whole_exposed = whole_exposed && sub.exposed == 1.0f;
  double omega = 0.0;
  if (uniform && seen == subs.size() && whole_exposed) {
    omega = triangle_solid_angle(light.position, patch.vertices[0], patch.vertices[1], patch.vertices[2]);
  } else {
    for (std::size_t q = 0; q < subs.size(); ++q) {
      if (visible[q]) {
        omega += static_cast<double>(shape[q]) *
                 over_exposed_part(subs[q], [&](const glm::vec3& a, const glm::vec3& b, const glm::vec3& c) {
                   return triangle_solid_angle(light.position, a, b, c);
                 });
      }
    }
  }
  return to_double(light.color) * (omega / exposed_area);
}

/// The five probe directions of buried() and patches_facing_thin_gaps(): `normal`, and tilted 60 degrees from it
/// towards four sides.
std::array<glm::vec3, 5> probe_directions(const glm::vec3& normal) {
  const glm::vec3 helper = std::fabs(normal.x) < 0.9f ? glm::vec3(1, 0, 0) : glm::vec3(0, 1, 0);
  const glm::vec3 t1 = glm::normalize(glm::cross(normal, helper));
  const glm::vec3 t2 = glm::cross(normal, t1);
  const float c = 0.5f, s = 0.8660254f;  // cos and sin of 60 degrees
  return {normal, normal * c + t1 * s, normal * c - t1 * s, normal * c + t2 * s, normal * c - t2 * s};
}

/// True when most of five rays from `sample` (along `normal`, and tilted 60 degrees from it towards four
/// sides) first meet the back of a one-sided triangle: the sample lies inside closed geometry (a double-sided
/// triangle has no back, so it closes nothing). One ray is not enough: a sample inside a wall looking along it
/// meets little but its ends. Where two closed meshes touch (a wall standing on a floor slab, under a ceiling slab)
/// a ray meets two coincident faces at the same distance, the front of one and the back of the other: a back within
/// `coincident` of the first hit counts, since from outside every solid such a pair cannot be reached but through
/// the solid whose back it is.
bool buried(const Scene& scene, const RayCaster& caster, const glm::vec3& sample, const glm::vec3& normal,
            float coincident) {
  const std::array<glm::vec3, 5> directions = probe_directions(normal);
  int back = 0;
  for (const glm::vec3& d : directions) {
    const RayCaster::Hits hits = caster.intersect_coincident(sample, d, coincident);
    for (int k = 0; k < hits.count; ++k) {
      const auto t = static_cast<std::size_t>(hits.hit[static_cast<std::size_t>(k)].triangle);
      if (scene.materials[scene.triangle_material[t]].double_sided) continue;
      const glm::vec3 a = scene.positions[scene.indices[3 * t]];
      const glm::vec3 face =
          glm::cross(scene.positions[scene.indices[3 * t + 1]] - a, scene.positions[scene.indices[3 * t + 2]] - a);
      if (glm::dot(face, d) > 0.0f) {
        ++back;
        break;
      }
    }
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
    float kept = 0.0f;
    for (SubTriangle& sub : samples[p]) {
      glm::vec3 exposed_sum(0.0f);
      std::uint32_t exposed = 0, probes = 0;
      for_each_similar_piece(sub.corners[0], sub.corners[1], sub.corners[2], kExposureProbes,
                             [&](const glm::vec3& a, const glm::vec3& b, const glm::vec3& c) {
                               const glm::vec3 probe = lift((a + b + c) / 3.0f, patch.normal, epsilon);
                               const std::uint32_t bit = 1u << probes++;
                               if (buried(scene, caster, probe, patch.normal, 10.0f * epsilon)) {
                                 sub.exposed_pieces &= ~bit;
                                 return;
                               }
                               exposed_sum += probe;
                               ++exposed;
                             });
      sub.exposed = static_cast<float>(exposed) / static_cast<float>(probes);
      sub.buried = exposed == 0;
      if (sub.buried) continue;
      if (exposed < probes) sub.sample = exposed_sum / static_cast<float>(exposed);
      centre += (sub.sample - patch.normal * epsilon) * sub.exposed;
      kept += sub.exposed;
    }
    patch.exposed_area = static_cast<float>(patch.area * exposed_share(samples[p]));
    patch.exposed_centre = kept > 0.0f ? centre / kept : patch.centre;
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

  std::vector<std::int64_t> exposed;
  for (std::int64_t p = 0; p < count; ++p) {
    if (patches[p].exposed_area > 0.0f) exposed.push_back(p);
  }
  auto last_report = std::chrono::steady_clock::now();
  auto report = [&](double fraction) {
    if (options.progress && seconds_since(last_report) > 0.1) {
      options.progress({1.0, solution.shots, fraction, seconds_since(started), false});
      last_report = std::chrono::steady_clock::now();
    }
  };

  // Every pair's coupling estimated once and kept where they fit; otherwise each shot estimates its shooter's
  // couplings afresh (the same numbers, at far more cost: a patch shoots several times). Without progressive shots
  // only the emitters shoot, once each: their couplings are estimated as they shoot.
  std::optional<std::vector<std::vector<Coupling>>> stored;
  if (options.max_shots > 0) {
    stored = estimate_couplings(patches, samples, exposed, caster, options.max_stored_couplings, [&](double share) {
      if (options.progress && seconds_since(last_report) > 0.1) {
        RadiosityProgress p;
        p.couplings_done = share;
        p.seconds = seconds_since(started);
        options.progress(p);
        last_report = std::chrono::steady_clock::now();
      }
    });
  }
  solution.stored_couplings = stored.has_value();

  // Shoots exitance `exitance` from patch `shooter`: Delta E_j = Delta B_i G_ij / A_j, the power leaving the shooter
  // towards j spread over j's exposed area (G reaches buried sub-triangles of j never). Adds it to `irradiance` and,
  // times the albedo, to `unshot` when given, listing the receivers in `received`.
  std::vector<std::int64_t> received;
  std::vector<double> fresh(stored ? 0 : patches.size(), 0.0);
  auto shoot = [&](std::int64_t shooter, const glm::dvec3& exitance, std::vector<glm::dvec3>* unshot) {
    received.clear();
    auto add = [&](std::int64_t j, double g) {
      const glm::dvec3 e = exitance * (g / static_cast<double>(patches[j].exposed_area));
      irradiance[j] += e;
      if (unshot) (*unshot)[j] += e * to_double(patches[j].albedo);
      received.push_back(j);
    };
    if (stored) {
      for (const Coupling& c : (*stored)[shooter]) add(c.receiver, static_cast<double>(c.value));
      return;
    }
#pragma omp parallel for schedule(dynamic, 64)
    for (std::int64_t j = 0; j < count; ++j) {
      fresh[j] = 0.0;
      if (j == shooter || patches[j].exposed_area <= 0.0f) continue;
      // Rounded as a stored coupling is, so that both ways give the same solution.
      fresh[j] = static_cast<double>(static_cast<float>(coupling(patches, samples, shooter, j, caster)));
    }
    for (std::int64_t j = 0; j < count; ++j) {
      if (fresh[j] > 0.0) add(j, fresh[j]);
    }
  };

  // Emitting patches shoot their emission once: direct light, like the punctual lights'. What they reflect
  // (from the lights, or from each other) goes the progressive way.
  double emission_left = 0.0;
  for (std::int64_t e : emitters) emission_left += unshot_power(to_double(patches[e].emitted), patches[e].exposed_area);
  for (std::int64_t e : emitters) {
    shoot(e, to_double(patches[e].emitted), nullptr);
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

  // Progressive refinement: shoot from the patch with the most unshot power until little is left. The largest is
  // kept in a tree of maxima (a shot touches only its receivers); the total is summed afresh now and then and
  // before it is trusted to stop, so that rounding in the running sum never decides.
  MostUnshot most(patches.size());
  double total = 0.0;
  auto sum_unshot = [&] {
    double sum = 0.0;
    for (std::int64_t p = 0; p < count; ++p) sum += unshot_power(unshot[p], patches[p].exposed_area);
    return sum;
  };
  for (std::int64_t p = 0; p < count; ++p) most.set(p, unshot_power(unshot[p], patches[p].exposed_area));
  total = sum_unshot();
  for (;;) {
    const double fraction = solution.emitted_power > 0.0 ? total / solution.emitted_power : 0.0;
    if (fraction < options.tolerance || solution.shots % 1024 == 0) total = sum_unshot();
    solution.unshot_power = total;
    solution.unshot_fraction = solution.emitted_power > 0.0 ? total / solution.emitted_power : 0.0;
    solution.converged = solution.unshot_fraction < options.tolerance;
    report(solution.unshot_fraction);
    const std::int64_t shooter = most.largest();
    if (solution.converged || solution.shots >= options.max_shots || !(most.value(shooter) > 0.0)) break;

    const glm::dvec3 exitance = unshot[shooter];
    total -= most.value(shooter);
    unshot[shooter] = glm::dvec3(0.0);
    most.set(shooter, 0.0);
    shoot(shooter, exitance, &unshot);
    most.set_all(received, [&](std::int64_t j) {
      const double power = unshot_power(unshot[j], patches[j].exposed_area);
      total += power - most.value(j);
      return power;
    });
    ++solution.shots;
  }

  solution.irradiance.resize(patches.size());
  for (std::size_t p = 0; p < patches.size(); ++p) solution.irradiance[p] = glm::vec3(irradiance[p]);
  solution.seconds = seconds_since(started);
  solution.rays = caster.rays();
  if (options.progress) options.progress({1.0, solution.shots, solution.unshot_fraction, solution.seconds, true});
  return solution;
}

}  // namespace irvol
