// Pictures measured against a path-traced reference (irvol/compare.hpp): the faces a picture sees, and block figures
// of a candidate image with the reference's own noise taken out.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <tuple>

#include <glm/geometric.hpp>

#include "irvol/compare.hpp"
#include "irvol/error.hpp"

namespace irvol {

namespace {

double channel_mean(const glm::dvec3& c) { return (c.x + c.y + c.z) / 3.0; }

/// "+y at y=0.250" for a normal within 1e-3 of an axis, else "(0.940, 0.000, 0.342) at 1.234" (the plane's offset).
std::string facing(const glm::vec3& n, float offset) {
  const char* axes = "xyz";
  char text[96];
  for (int a = 0; a < 3; ++a) {
    if (std::fabs(std::fabs(n[a]) - 1.0f) < 1e-3f) {
      std::snprintf(text, sizeof text, "facing %c%c at %c=%.3f", n[a] > 0.0f ? '+' : '-', axes[a], axes[a],
                    static_cast<double>(n[a] > 0.0f ? offset : -offset));
      return text;
    }
  }
  std::snprintf(text, sizeof text, "facing (%.3f, %.3f, %.3f) at %.3f", static_cast<double>(n.x),
                static_cast<double>(n.y), static_cast<double>(n.z), static_cast<double>(offset));
  return text;
}

}  // namespace

PictureRegions picture_regions(const Scene& scene, const std::vector<Patch>& patches, const PrimaryHits& hits) {
  const Bounds bounds = scene.bounds();
  const float size = bounds.empty() ? 1.0f : std::max(1e-6f, glm::length(bounds.extent()));
  // The node that placed a triangle's first vertex (nodes hold disjoint vertex ranges); -1 for none.
  const auto node_of = [&scene](std::uint32_t triangle) {
    const std::size_t vertex = scene.indices.at(3 * static_cast<std::size_t>(triangle));
    for (std::size_t n = 0; n < scene.nodes.size(); ++n) {
      const SceneNode& node = scene.nodes[n];
      if (vertex >= node.first_vertex && vertex < node.first_vertex + node.vertex_count) return static_cast<int>(n);
    }
    return -1;
  };
  // A face's key: node, material, the normal and the plane's offset quantised (1e-3 of a unit normal, 1e-4 of the
  // scene's diagonal), so that the triangles of one planar face share it.
  using Key = std::tuple<int, std::uint32_t, long, long, long, long>;
  std::map<Key, int> region_of_key;
  std::map<std::int64_t, int> region_of_patch;
  PictureRegions regions;
  regions.of_pixel.assign(hits.patch.size(), -1);
  for (std::size_t i = 0; i < hits.patch.size(); ++i) {
    const std::int64_t p = hits.patch[i];
    if (p < 0) continue;
    const Patch& patch = patches.at(static_cast<std::size_t>(p));
    if (patch.emitted.x > 0.0f || patch.emitted.y > 0.0f || patch.emitted.z > 0.0f) continue;
    const auto known = region_of_patch.find(p);
    if (known != region_of_patch.end()) {
      regions.of_pixel[i] = known->second;
      continue;
    }
    const int node = node_of(patch.triangle);
    const std::uint32_t material = scene.triangle_material.at(patch.triangle);
    const float offset = glm::dot(patch.normal, patch.vertices[0]);
    const auto q = [](float x, float unit) { return std::lround(static_cast<double>(x / unit)); };
    const Key key{node,
                  material,
                  q(patch.normal.x, 1e-3f),
                  q(patch.normal.y, 1e-3f),
                  q(patch.normal.z, 1e-3f),
                  q(offset, 1e-4f * size)};
    auto [entry, added] = region_of_key.emplace(key, static_cast<int>(regions.names.size()));
    if (added) {
      const std::string node_name = node >= 0 ? scene.nodes[static_cast<std::size_t>(node)].name : "scene";
      regions.names.push_back(node_name + ", " + scene.materials.at(material).name + ", " +
                              facing(patch.normal, offset));
    }
    region_of_patch.emplace(p, entry->second);
    regions.of_pixel[i] = entry->second;
  }
  // A pixel on a face's outline also covers what is beside it (the path tracer's samples spread over the pixel, the
  // candidate's lookups are at its centre): only pixels whose 8 neighbours lie in the same face count.
  const std::vector<int> faces = regions.of_pixel;
  const int width = hits.width, height = hits.height;
  const auto at = [&faces, width](int x, int y) {
    return faces[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x)];
  };
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int face = at(x, y);
      bool inside = face >= 0;
      for (int dy = -1; dy <= 1 && inside; ++dy) {
        for (int dx = -1; dx <= 1 && inside; ++dx) {
          const int nx = x + dx, ny = y + dy;
          inside = nx >= 0 && ny >= 0 && nx < width && ny < height && at(nx, ny) == face;
        }
      }
      if (!inside)
        regions.of_pixel[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x)] =
            -1;
    }
  }
  return regions;
}

ImageComparison compare_images(const std::vector<glm::vec3>& reference,
                               const std::vector<glm::vec3>& reference_variance,
                               const std::vector<glm::vec3>& candidate, const PictureRegions& regions, int width,
                               int height, int block) {
  const std::size_t pixels =
      static_cast<std::size_t>(std::max(0, width)) * static_cast<std::size_t>(std::max(0, height));
  if (width < 1 || height < 1 || reference.size() != pixels || reference_variance.size() != pixels ||
      candidate.size() != pixels || regions.of_pixel.size() != pixels) {
    throw UsageError("comparing images: " + std::to_string(reference.size()) + ", " +
                     std::to_string(reference_variance.size()) + ", " + std::to_string(candidate.size()) + " and " +
                     std::to_string(regions.of_pixel.size()) + " pixels for an image of " + std::to_string(width) +
                     "x" + std::to_string(height));
  }
  if (block < 1 || block > 64) {
    throw UsageError("comparing images: blocks of " + std::to_string(block) + " pixels: expected 1 to 64");
  }

  // Sums per region (the last entry: the whole image) over the blocks that count.
  struct Sums {
    double squared_error = 0.0, variance = 0.0, reference = 0.0, candidate = 0.0;
    double sx = 0.0, sy = 0.0, sxx = 0.0, syy = 0.0, sxy = 0.0;
    std::size_t blocks = 0;
  };
  const std::size_t region_count = regions.names.size();
  std::vector<Sums> sums(region_count + 1);
  std::vector<glm::dvec3> ref(region_count + 1), var(region_count + 1), cand(region_count + 1);
  std::vector<int> count(region_count + 1);
  const auto add_block = [&](std::size_t r, int inside) {
    Sums& s = sums[r];
    const double n = count[r];
    if (count[r] == 0 || 2 * count[r] < inside) return;
    const glm::dvec3 rb = ref[r] / n, cb = cand[r] / n, vb = var[r] / (n * n);
    const glm::dvec3 d = cb - rb;
    s.squared_error += glm::dot(d, d);
    s.variance += vb.x + vb.y + vb.z;
    s.reference += rb.x + rb.y + rb.z;
    s.candidate += cb.x + cb.y + cb.z;
    const double x = channel_mean(cb), y = channel_mean(rb);
    s.sx += x, s.sy += y, s.sxx += x * x, s.syy += y * y, s.sxy += x * y;
    ++s.blocks;
  };
  for (int by = 0; by < height; by += block) {
    for (int bx = 0; bx < width; bx += block) {
      std::fill(ref.begin(), ref.end(), glm::dvec3(0.0));
      std::fill(var.begin(), var.end(), glm::dvec3(0.0));
      std::fill(cand.begin(), cand.end(), glm::dvec3(0.0));
      std::fill(count.begin(), count.end(), 0);
      const int inside = (std::min(height, by + block) - by) * (std::min(width, bx + block) - bx);
      for (int y = by; y < std::min(height, by + block); ++y) {
        for (int x = bx; x < std::min(width, bx + block); ++x) {
          const std::size_t i =
              static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x);
          const int r = regions.of_pixel[i];
          if (r < 0) continue;
          if (static_cast<std::size_t>(r) >= region_count) {
            throw UsageError("comparing images: pixel region " + std::to_string(r) + " of " +
                             std::to_string(region_count));
          }
          for (const std::size_t into : {static_cast<std::size_t>(r), region_count}) {
            ref[into] += glm::dvec3(reference[i]);
            var[into] += glm::dvec3(reference_variance[i]);
            cand[into] += glm::dvec3(candidate[i]);
            ++count[into];
          }
        }
      }
      for (std::size_t r = 0; r <= region_count; ++r) add_block(r, inside);
    }
  }
  const auto metrics = [](const Sums& s) {
    ImageMetrics m;
    m.blocks = s.blocks;
    if (s.blocks == 0) {
      m.relative_rmse = m.reference_noise = m.relative_rmse_denoised = m.correlation = m.mean_ratio = std::nan("");
      return m;
    }
    const double values = 3.0 * static_cast<double>(s.blocks);
    const double mean = s.reference / values;
    const double mse = s.squared_error / values, noise = s.variance / values;
    const double nan = std::nan("");
    m.relative_rmse = mean > 0.0 ? std::sqrt(mse) / mean : nan;
    m.reference_noise = mean > 0.0 ? std::sqrt(noise) / mean : nan;
    m.relative_rmse_denoised = mean > 0.0 ? std::sqrt(std::max(0.0, mse - noise)) / mean : nan;
    const double n = static_cast<double>(s.blocks);
    const double cov = s.sxy - s.sx * s.sy / n, vx = s.sxx - s.sx * s.sx / n, vy = s.syy - s.sy * s.sy / n;
    m.correlation = vx > 0.0 && vy > 0.0 ? cov / std::sqrt(vx * vy) : nan;
    m.mean_ratio = s.reference > 0.0 ? s.candidate / s.reference : nan;
    return m;
  };
  ImageComparison out;
  out.whole = metrics(sums[region_count]);
  for (std::size_t r = 0; r < region_count; ++r) out.regions.push_back(metrics(sums[r]));
  return out;
}

}  // namespace irvol
