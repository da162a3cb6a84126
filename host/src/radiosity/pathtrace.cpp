// The path-traced reference (irvol/pathtrace.hpp): a unidirectional path tracer with next-event estimation over
// Embree's ray queries (RayCaster). Emission is counted where the camera sees it directly and through the light
// samples at every surface, never by a path that happens to hit an emitter after a reflection, so nothing is counted
// twice.
#include "irvol/pathtrace.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>

#include "irvol/error.hpp"
#include "irvol/radiosity.hpp"

namespace irvol {
namespace {

constexpr double kPi = 3.14159265358979323846;
/// Backs of one-sided surfaces a camera ray passes through before it gives up (as compare's primary rays).
constexpr int kMaxBacksPassed = 15;

/// SplitMix64's output function: a bijection of 64-bit words that mixes every bit into every other.
std::uint64_t mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

/// SplitMix64: a small, well-mixed generator; one per pixel. Its state walks by a fixed step, so two streams
/// whose starting states differ by a few steps are the same numbers shifted: each pixel's starting state is a
/// hash of the seed and the pixel, which puts any two streams' overlap out of reach.
struct Random {
  std::uint64_t state;
  Random(std::uint64_t seed, std::uint64_t stream) : state(mix64(mix64(seed) ^ (stream + 0x632be59bd9b4e019ull))) {}
  std::uint64_t next() { return mix64(state += 0x9e3779b97f4a7c15ull); }
  /// Uniform in [0, 1).
  double uniform() { return static_cast<double>(next() >> 11) * (1.0 / 9007199254740992.0); }
};

struct Triangle {
  glm::dvec3 a, b, c;
  glm::dvec3 normal;  // unit, of the counter-clockwise winding
  double area = 0.0;
  const Material* material = nullptr;
};

/// A direction around unit n, cosine-distributed.
glm::dvec3 cosine_direction(const glm::dvec3& n, Random& random) {
  const double r = std::sqrt(random.uniform());
  const double phi = 2.0 * kPi * random.uniform();
  const glm::dvec3 helper = std::fabs(n.x) < 0.9 ? glm::dvec3(1.0, 0.0, 0.0) : glm::dvec3(0.0, 1.0, 0.0);
  const glm::dvec3 t1 = glm::normalize(glm::cross(n, helper));
  const glm::dvec3 t2 = glm::cross(n, t1);
  return r * std::cos(phi) * t1 + r * std::sin(phi) * t2 + std::sqrt(std::max(0.0, 1.0 - r * r)) * n;
}

double luminance(const glm::vec3& c) { return (static_cast<double>(c.x) + c.y + c.z) / 3.0; }

}  // namespace

void PathTraceOptions::validate() const {
  if (width < 1 || width > 16384 || height < 1 || height > 16384) {
    throw UsageError("path tracing: an image of " + std::to_string(width) + "x" + std::to_string(height) +
                     " pixels: expected 1 to 16384 a side");
  }
  if (samples < 1 || samples > 1000000) {
    throw UsageError("path tracing: " + std::to_string(samples) + " samples per pixel: expected 1 to 1000000");
  }
  if (max_bounces < 0 || max_bounces > 1000) {
    throw UsageError("path tracing: " + std::to_string(max_bounces) + " bounces: expected 0 to 1000");
  }
}

std::vector<glm::vec3> PathTraceImage::total() const {
  std::vector<glm::vec3> out(direct.size());
  for (std::size_t p = 0; p < direct.size(); ++p) out[p] = direct[p] + indirect[p];
  return out;
}

PathTraceImage path_trace(const Scene& scene, const glm::mat4& view_projection, const PathTraceOptions& options) {
  options.validate();
  if (scene.triangle_count() == 0) throw SceneError(scene.name + ": no triangles to path-trace");
  const RayCaster caster(scene);
  const Bounds& bounds = caster.bounds();
  const double diagonal = std::max(1e-6, static_cast<double>(glm::length(bounds.extent())));
  const double epsilon = 1e-5 * diagonal;  // a ray leaves its surface by this much

  std::vector<Triangle> triangles(scene.triangle_count());
  std::vector<std::size_t> emitters;
  std::vector<double> emitter_cdf;  // by emitted power: area x mean radiance (x 2 for double-sided)
  double emitted = 0.0;
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    Triangle& tri = triangles[t];
    tri.a = glm::dvec3(scene.positions[scene.indices[3 * t]]);
    tri.b = glm::dvec3(scene.positions[scene.indices[3 * t + 1]]);
    tri.c = glm::dvec3(scene.positions[scene.indices[3 * t + 2]]);
    const glm::dvec3 cross = glm::cross(tri.b - tri.a, tri.c - tri.a);
    tri.area = 0.5 * glm::length(cross);
    tri.normal = tri.area > 0.0 ? glm::normalize(cross) : glm::dvec3(0.0, 0.0, 1.0);
    tri.material = &scene.materials.at(scene.triangle_material.at(t));
    const double power = tri.area * luminance(tri.material->emission) * (tri.material->double_sided ? 2.0 : 1.0);
    if (power > 0.0) {
      emitted += power;
      emitters.push_back(t);
      emitter_cdf.push_back(emitted);
    }
  }
  const glm::dmat4 inverse = glm::inverse(glm::dmat4(view_projection));

  PathTraceImage image;
  image.width = options.width;
  image.height = options.height;
  image.samples = options.samples;
  const std::size_t pixels = static_cast<std::size_t>(options.width) * static_cast<std::size_t>(options.height);
  image.direct.assign(pixels, glm::vec3(0.0f));
  image.indirect.assign(pixels, glm::vec3(0.0f));
  image.indirect_variance.assign(pixels, glm::vec3(0.0f));
  image.total_variance.assign(pixels, glm::vec3(0.0f));
  std::vector<double> variance_of_mean(pixels, 0.0);

  // The light reflected at surface point p (unit normal n facing the arriving ray, albedo rho) from the lights and
  // one power-sampled point of the emitters, each through a shadow ray.
  const auto light_at = [&](const glm::dvec3& p, const glm::dvec3& n, const glm::dvec3& rho, Random& random) {
    glm::dvec3 sum(0.0);
    const glm::dvec3 from = p + epsilon * n;
    for (const Light& light : scene.lights) {
      const IncidentLight in = incident_light(light, glm::vec3(p));
      const double cosine = glm::dot(n, glm::dvec3(in.to_light));
      if (!(cosine > 0.0) || (in.irradiance.x == 0.0f && in.irradiance.y == 0.0f && in.irradiance.z == 0.0f)) continue;
      const double reach = std::isfinite(in.distance) ? static_cast<double>(in.distance) : 4.0 * diagonal;
      const glm::dvec3 to = p + reach * glm::dvec3(in.to_light);
      if (caster.occluded(glm::vec3(from), glm::vec3(to))) continue;
      sum += rho / kPi * glm::dvec3(in.irradiance) * cosine;
    }
    if (!emitters.empty()) {
      const double pick = random.uniform() * emitted;
      const std::size_t k = static_cast<std::size_t>(
          std::min<std::ptrdiff_t>(std::lower_bound(emitter_cdf.begin(), emitter_cdf.end(), pick) - emitter_cdf.begin(),
                                   static_cast<std::ptrdiff_t>(emitters.size()) - 1));
      const Triangle& e = triangles[emitters[k]];
      const double pick_probability = (emitter_cdf[k] - (k > 0 ? emitter_cdf[k - 1] : 0.0)) / emitted;
      double u = random.uniform(), v = random.uniform();
      if (u + v > 1.0) {
        u = 1.0 - u;
        v = 1.0 - v;
      }
      const glm::dvec3 x = e.a + u * (e.b - e.a) + v * (e.c - e.a);
      const glm::dvec3 w = x - p;
      const double d2 = glm::dot(w, w);
      if (d2 > 0.0 && pick_probability > 0.0) {
        const glm::dvec3 wi = w / std::sqrt(d2);
        const double cos_here = glm::dot(n, wi);
        const double cos_there = e.material->double_sided ? std::fabs(glm::dot(e.normal, wi)) : -glm::dot(e.normal, wi);
        if (cos_here > 0.0 && cos_there > 0.0 && !caster.occluded(glm::vec3(from), glm::vec3(x))) {
          const double pdf = pick_probability / e.area;  // per unit area of the emitters
          sum += rho / kPi * glm::dvec3(e.material->emission) * (cos_here * cos_there / (d2 * pdf));
        }
      }
    }
    return sum;
  };

#pragma omp parallel for schedule(dynamic, 1)
  for (int y = 0; y < options.height; ++y) {
    for (int x = 0; x < options.width; ++x) {
      const std::size_t pixel =
          static_cast<std::size_t>(y) * static_cast<std::size_t>(options.width) + static_cast<std::size_t>(x);
      Random random(options.seed, pixel);
      glm::dvec3 direct_sum(0.0), indirect_sum(0.0);
      double sum = 0.0, sum_squares = 0.0;
      glm::dvec3 indirect_squares(0.0), total_sum(0.0), total_squares(0.0);
      for (int s = 0; s < options.samples; ++s) {
        const double ndc_x = (x + random.uniform()) / options.width * 2.0 - 1.0;
        const double ndc_y = 1.0 - (y + random.uniform()) / options.height * 2.0;
        const glm::dvec4 near = inverse * glm::dvec4(ndc_x, ndc_y, -1.0, 1.0);
        const glm::dvec4 far = inverse * glm::dvec4(ndc_x, ndc_y, 1.0, 1.0);
        glm::dvec3 origin = glm::dvec3(near) / near.w;
        glm::dvec3 dir = glm::normalize(glm::dvec3(far) / far.w - origin);
        glm::dvec3 throughput(1.0);
        glm::dvec3 path_direct(0.0), path_indirect(0.0);
        int backs_passed = 0;
        for (int bounce = 0; bounce <= options.max_bounces; ++bounce) {
          const RayCaster::Hit hit = caster.intersect(glm::vec3(origin), glm::vec3(dir));
          if (hit.triangle < 0) break;
          const Triangle& tri = triangles[static_cast<std::size_t>(hit.triangle)];
          const glm::dvec3 p = origin + static_cast<double>(hit.distance) * dir;
          const bool front = glm::dot(tri.normal, dir) < 0.0;
          if (!front && !tri.material->double_sided) {
            // The camera's ray goes on through the back of a one-sided surface (compare's pictures do the same), so a
            // camera outside a closed room sees into it; a reflected ray that meets one ends (it is inside geometry).
            if (bounce > 0 || ++backs_passed > kMaxBacksPassed) break;
            origin = p + dir * (1e-4 * std::max(static_cast<double>(hit.distance), 1e-3));
            --bounce;
            continue;
          }
          const glm::dvec3 n = front ? tri.normal : -tri.normal;
          if (bounce == 0) path_direct += glm::dvec3(tri.material->emission);
          const glm::dvec3 rho(tri.material->base_color);
          const glm::dvec3 reflected = throughput * light_at(p, n, rho, random);
          (bounce == 0 ? path_direct : path_indirect) += reflected;
          throughput *= rho;  // the cosine-distributed direction's density cancels the cosine over pi
          if (bounce >= 3) {
            const double keep = std::min(0.95, std::max({throughput.x, throughput.y, throughput.z}));
            if (!(random.uniform() < keep)) break;
            throughput /= keep;
          }
          if (throughput.x == 0.0 && throughput.y == 0.0 && throughput.z == 0.0) break;
          origin = p + epsilon * n;
          dir = cosine_direction(n, random);
        }
        direct_sum += path_direct;
        indirect_sum += path_indirect;
        const double value =
            (path_direct.x + path_direct.y + path_direct.z + path_indirect.x + path_indirect.y + path_indirect.z) / 3.0;
        sum += value;
        sum_squares += value * value;
        const glm::dvec3 path_total = path_direct + path_indirect;
        indirect_squares += path_indirect * path_indirect;
        total_sum += path_total;
        total_squares += path_total * path_total;
      }
      const double n = options.samples;
      image.direct[pixel] = glm::vec3(direct_sum / n);
      image.indirect[pixel] = glm::vec3(indirect_sum / n);
      // The unbiased sample variance over n, the variance of the mean's estimate (0 for a single sample).
      const auto of_mean = [n](double s, double squares) {
        return n > 1.0 ? std::max(0.0, (squares / n - (s / n) * (s / n)) * n / (n - 1.0)) / n : 0.0;
      };
      variance_of_mean[pixel] = of_mean(sum, sum_squares);
      for (int c = 0; c < 3; ++c) {
        image.indirect_variance[pixel][c] = static_cast<float>(of_mean(indirect_sum[c], indirect_squares[c]));
        image.total_variance[pixel][c] = static_cast<float>(of_mean(total_sum[c], total_squares[c]));
      }
    }
  }
  double mean = 0.0, variance = 0.0;
  for (std::size_t p = 0; p < pixels; ++p) {
    mean += luminance(image.direct[p] + image.indirect[p]);
    variance += variance_of_mean[p];
  }
  mean /= static_cast<double>(pixels);
  variance /= static_cast<double>(pixels) * static_cast<double>(pixels);
  image.relative_error = mean > 0.0 ? std::sqrt(variance) / mean : 0.0;
  return image;
}

}  // namespace irvol
