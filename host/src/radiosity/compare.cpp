// The comparison metrics of irvol/compare.hpp.
#include "irvol/compare.hpp"

#include <cmath>
#include <limits>
#include <string>

#include <glm/geometric.hpp>
#include <glm/vec2.hpp>

#include "irvol/error.hpp"

namespace irvol {

namespace {

double sum3(const glm::dvec3& v) { return v.x + v.y + v.z; }

}  // namespace

ComparisonMetrics compare_irradiance(const std::vector<float>& areas, const std::vector<glm::vec3>& reference,
                                     const std::vector<glm::vec3>& candidate, const std::vector<bool>& unlit) {
  const std::size_t n = areas.size();
  if (n == 0) throw UsageError("compare: no patches to compare");
  if (reference.size() != n || candidate.size() != n || unlit.size() != n) {
    throw UsageError("compare: " + std::to_string(n) + " areas but " + std::to_string(reference.size()) +
                     " reference, " + std::to_string(candidate.size()) + " candidate and " +
                     std::to_string(unlit.size()) + " mask values");
  }
  ComparisonMetrics m;
  m.patches = n;

  double vr = 0.0, vv = 0.0;
  for (std::size_t p = 0; p < n; ++p) {
    const glm::dvec3 v(candidate[p]), r(reference[p]);
    vr += areas[p] * glm::dot(v, r);
    vv += areas[p] * glm::dot(v, v);
  }
  m.scale = vv > 0.0 ? vr / vv : 0.0;

  double err_unscaled = 0.0;
  for (std::size_t p = 0; p < n; ++p) {
    const glm::dvec3 d = glm::dvec3(candidate[p]) - glm::dvec3(reference[p]);
    err_unscaled += areas[p] * glm::dot(d, d);
  }
  double err = 0.0, ref = 0.0, err_unlit = 0.0, ref_unlit = 0.0, leak_v = 0.0, leak_r = 0.0;
  double w = 0.0, mean_v = 0.0, mean_r = 0.0;
  for (std::size_t p = 0; p < n; ++p) {
    const glm::dvec3 v = glm::dvec3(candidate[p]) * m.scale, r(reference[p]);
    const double a = areas[p];
    const glm::dvec3 d = v - r;
    err += a * glm::dot(d, d);
    ref += a * glm::dot(r, r);
    if (unlit[p]) {
      ++m.unlit_patches;
      err_unlit += a * glm::dot(d, d);
      ref_unlit += a * glm::dot(r, r);
      leak_v += a * sum3(v);
      leak_r += a * sum3(r);
    }
    w += a;
    mean_v += a * sum3(v) / 3.0;
    mean_r += a * sum3(r) / 3.0;
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  m.relative_rmse = ref > 0.0 ? std::sqrt(err / ref) : nan;
  m.relative_rmse_unscaled = ref > 0.0 ? std::sqrt(err_unscaled / ref) : nan;
  m.relative_rmse_unlit = ref_unlit > 0.0 ? std::sqrt(err_unlit / ref_unlit) : nan;
  m.leak_ratio = leak_r > 0.0 ? leak_v / leak_r : nan;

  mean_v /= w;
  mean_r /= w;
  double cov = 0.0, var_v = 0.0, var_r = 0.0;
  for (std::size_t p = 0; p < n; ++p) {
    const double v = sum3(glm::dvec3(candidate[p]) * m.scale) / 3.0 - mean_v;
    const double r = sum3(glm::dvec3(reference[p])) / 3.0 - mean_r;
    cov += areas[p] * v * r;
    var_v += areas[p] * v * v;
    var_r += areas[p] * r * r;
  }
  m.correlation = var_v > 0.0 && var_r > 0.0 ? cov / std::sqrt(var_v * var_r) : nan;

  // mean_r is the area-weighted mean of the channel mean: the threshold is 10 % of the mean channel sum.
  const double bright = 0.1 * 3.0 * mean_r;
  auto chroma = [](const glm::dvec3& c) {
    const double total = sum3(c);
    return total > 0.0 ? glm::dvec2(c.x / total, c.y / total) : glm::dvec2(1.0 / 3.0, 1.0 / 3.0);
  };
  double chroma_sum = 0.0, chroma_area = 0.0;
  for (std::size_t p = 0; p < n; ++p) {
    const glm::dvec3 r(reference[p]);
    if (!(sum3(r) > bright)) continue;
    const glm::dvec2 d = chroma(glm::dvec3(candidate[p])) - chroma(r);
    chroma_sum += areas[p] * 0.5 * (std::abs(d.x) + std::abs(d.y));
    chroma_area += areas[p];
  }
  m.chroma_error = chroma_area > 0.0 ? chroma_sum / chroma_area : nan;
  return m;
}

}  // namespace irvol
