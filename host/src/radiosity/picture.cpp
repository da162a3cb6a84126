// Pictures for `irvol compare`: primary rays through Embree, so the radiosity solution and the volume are
// drawn from exactly the same hit points, and an error map between them.
#include <algorithm>
#include <cmath>
#include <string>

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include "irvol/compare.hpp"
#include "irvol/error.hpp"

namespace irvol {

namespace {

float luminance(const glm::vec3& c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }

Image blank(int width, int height) {
  Image image;
  image.width = width;
  image.height = height;
  image.rgb.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3, 0);
  return image;
}

}  // namespace

PrimaryHits cast_primary_rays(const RayCaster& caster, const std::vector<Patch>& patches, const PictureCamera& camera,
                              int width, int height) {
  if (width < 1 || width > 16384 || height < 1 || height > 16384) {
    throw UsageError("image size " + std::to_string(width) + "x" + std::to_string(height) + ": expected 1 to 16384");
  }
  const glm::vec3 forward = glm::normalize(camera.target - camera.eye);
  const glm::vec3 right = glm::normalize(glm::cross(forward, camera.up));
  const glm::vec3 up = glm::cross(right, forward);
  const float tan_half = std::tan(glm::radians(camera.fov_y_degrees) * 0.5f);
  const float aspect = static_cast<float>(width) / static_cast<float>(height);
  const PatchLocator locator(patches);

  PrimaryHits hits;
  hits.width = width;
  hits.height = height;
  const std::size_t pixels = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  hits.patch.assign(pixels, -1);
  hits.points.assign(pixels, glm::vec3(0.0f));
  hits.normals.assign(pixels, glm::vec3(0.0f));
#pragma omp parallel for schedule(dynamic, 4)
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const float sx = (2.0f * (static_cast<float>(x) + 0.5f) / static_cast<float>(width) - 1.0f) * tan_half * aspect;
      const float sy = (1.0f - 2.0f * (static_cast<float>(y) + 0.5f) / static_cast<float>(height)) * tan_half;
      const glm::vec3 direction = glm::normalize(forward + right * sx + up * sy);
      const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x);
      // Surfaces are one-sided: a ray meeting the back of one goes on through it, so a camera outside a
      // closed room sees into it (and both pictures show only the sides the solution lights). A double-sided
      // triangle has no back: the ray stops at the patch of the side it meets.
      glm::vec3 origin = camera.eye;
      for (int layer = 0; layer < 16; ++layer) {
        const RayCaster::Hit hit = caster.intersect(origin, direction);
        if (hit.triangle < 0) break;
        const glm::vec3 point = origin + direction * hit.distance;
        std::int64_t patch = locator.find(hit.triangle, hit.u, hit.v);
        if (patch >= 0 && glm::dot(patches[static_cast<std::size_t>(patch)].normal, direction) >= 0.0f) {
          patch = locator.find(hit.triangle, hit.u, hit.v, true);  // -1 for a one-sided triangle
        }
        if (patch >= 0 && glm::dot(patches[static_cast<std::size_t>(patch)].normal, direction) < 0.0f) {
          hits.patch[i] = patch;
          hits.points[i] = point;
          hits.normals[i] = patches[static_cast<std::size_t>(patch)].normal;
          break;
        }
        origin = point + direction * (1e-4f * std::max(hit.distance, 1e-3f));
      }
    }
  }
  return hits;
}

float picture_exposure(const std::vector<glm::vec3>& radiance, const std::vector<int>& region_of_pixel) {
  std::vector<float> lum;
  for (std::size_t i = 0; i < radiance.size() && i < region_of_pixel.size(); ++i) {
    if (region_of_pixel[i] >= 0) lum.push_back(luminance(radiance[i]));
  }
  if (lum.empty()) return 1.0f;
  const std::size_t at = std::min(lum.size() - 1, lum.size() * 95 / 100);
  std::nth_element(lum.begin(), lum.begin() + static_cast<std::ptrdiff_t>(at), lum.end());
  return lum[at] > 0.0f ? 4.0f / lum[at] : 1.0f;
}

Image tone_mapped(const std::vector<glm::vec3>& radiance, int width, int height, float exposure) {
  Image out;
  out.width = width;
  out.height = height;
  out.rgb.reserve(3 * radiance.size());
  for (const glm::vec3& r : radiance) {
    for (int c = 0; c < 3; ++c) {
      const float x = std::max(0.0f, r[c] * exposure);
      out.rgb.push_back(srgb_byte(x / (1.0f + x)));
    }
  }
  return out;
}

std::vector<Image> tone_mapped_pictures(const PrimaryHits& hits, const std::vector<Patch>& patches,
                                        const std::vector<std::vector<glm::vec3>>& irradiance_per_pixel) {
  std::vector<Image> images;
  if (irradiance_per_pixel.empty()) return images;
  const std::size_t pixels = hits.patch.size();
  // Exitance, pi times radiance: reflected albedo * E plus what the surface emits (the same in every image).
  std::vector<int> seen(pixels);
  for (std::size_t i = 0; i < pixels; ++i) seen[i] = hits.patch[i] >= 0 ? 0 : -1;
  std::vector<glm::vec3> exitance(pixels);
  float exposure = 1.0f;
  for (std::size_t image = 0; image < irradiance_per_pixel.size(); ++image) {
    for (std::size_t i = 0; i < pixels; ++i) {
      const std::int64_t p = hits.patch[i];
      exitance[i] = p < 0 ? glm::vec3(0.0f)
                          : patches[static_cast<std::size_t>(p)].albedo * irradiance_per_pixel[image][i] +
                                patches[static_cast<std::size_t>(p)].emitted;
    }
    if (image == 0) exposure = picture_exposure(exitance, seen);
    images.push_back(tone_mapped(exitance, hits.width, hits.height, exposure));
  }
  return images;
}

Image error_picture(const PrimaryHits& hits, const std::vector<glm::vec3>& reference,
                    const std::vector<glm::vec3>& candidate) {
  Image out = blank(hits.width, hits.height);
  for (std::size_t i = 0; i < hits.patch.size(); ++i) {
    if (hits.patch[i] < 0) continue;
    const float r = luminance(reference[i]), v = luminance(candidate[i]);
    if (!(r > 0.0f) && !(v > 0.0f)) continue;
    const float ratio = r > 0.0f && v > 0.0f ? std::log2(v / r) : (v > 0.0f ? 2.0f : -2.0f);
    const float t = std::clamp(ratio / 2.0f, -1.0f, 1.0f);
    // Diverging blue - white - red.
    const glm::vec3 colour = t >= 0.0f ? glm::mix(glm::vec3(1.0f), glm::vec3(0.8f, 0.05f, 0.05f), t)
                                       : glm::mix(glm::vec3(1.0f), glm::vec3(0.05f, 0.2f, 0.85f), -t);
    for (int ch = 0; ch < 3; ++ch) out.rgb[3 * i + static_cast<std::size_t>(ch)] = srgb_byte(colour[ch]);
  }
  return out;
}

Image side_by_side(const std::vector<Image>& images) {
  constexpr int kGap = 4;
  int width = 0, height = 0;
  for (const Image& image : images) {
    width += image.width + (width > 0 ? kGap : 0);
    height = std::max(height, image.height);
  }
  Image out = blank(width, height);
  int x0 = 0;
  for (const Image& image : images) {
    for (int y = 0; y < image.height; ++y) {
      std::copy_n(image.rgb.begin() + static_cast<std::ptrdiff_t>(3 * static_cast<std::size_t>(y) * image.width),
                  3 * image.width,
                  out.rgb.begin() + static_cast<std::ptrdiff_t>(3 * (static_cast<std::size_t>(y) * width + x0)));
    }
    x0 += image.width + kGap;
  }
  return out;
}

}  // namespace irvol
