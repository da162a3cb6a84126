// Measuring the irradiance volume against the radiosity reference (docs/method.md section 8): the metrics of
// `irvol compare`, and the pictures it draws by casting primary rays into the scene.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/io.hpp"
#include "irvol/radiosity.hpp"
#include "irvol/scene.hpp"

namespace irvol {

/// How well a candidate irradiance (the volume's, in its own units) matches the reference (radiosity's).
struct ComparisonMetrics {
  /// The one global scale s minimising sum over patches of area * |s V - R|^2 (all channels).
  double scale = 0.0;
  /// sqrt(sum area |s V - R|^2 / sum area |R|^2), over every patch.
  double relative_rmse = 0.0;
  /// The same with s = 1: the candidate as it is, in its own units (what a renderer adds to exact direct light).
  double relative_rmse_unscaled = 0.0;
  /// The same over the patches without direct light (mask), with the global scale s.
  double relative_rmse_unlit = 0.0;
  /// sum over unlit patches of area * (s V summed over channels) / the same of R: 1 is right, above 1 is light
  /// reaching where only reflected light should. NaN when the unlit patches receive nothing in the reference.
  double leak_ratio = 0.0;
  /// Area-weighted Pearson correlation of the per-patch mean of the three channels (scale-free).
  double correlation = 0.0;
  /// Area-weighted mean over the patches whose reference irradiance (channel sum) exceeds 10 % of its area-weighted
  /// mean, of (|dr| + |dg|) / 2, the differences of the chromaticities r / (r + g + b) and g / (r + g + b) of
  /// candidate and reference (scale-free; a black candidate counts as grey, 1/3 and 1/3). NaN without such patches.
  double chroma_error = 0.0;
  std::size_t patches = 0;
  std::size_t unlit_patches = 0;
};

/// Computes the metrics. `unlit` marks the patches without direct light; all vectors have one entry per
/// patch. Throws UsageError when the sizes differ or there are no patches.
ComparisonMetrics compare_irradiance(const std::vector<float>& areas, const std::vector<glm::vec3>& reference,
                                     const std::vector<glm::vec3>& candidate, const std::vector<bool>& unlit);

/// A pinhole camera for primary rays: eye, target, up, vertical field of view.
struct PictureCamera {
  glm::vec3 eye{0.0f};
  glm::vec3 target{0.0f, 0.0f, 1.0f};
  glm::vec3 up{0.0f, 1.0f, 0.0f};
  float fov_y_degrees = 45.0f;
};

/// What each pixel's primary ray hits: the patch (-1 for none), the world point and the patch's normal.
struct PrimaryHits {
  int width = 0;
  int height = 0;
  std::vector<std::int64_t> patch;  ///< row 0 at the top
  std::vector<glm::vec3> points;
  std::vector<glm::vec3> normals;
};

/// One ray through each pixel centre, passing through the backs of one-sided surfaces (a double-sided one stops it,
/// on the patch of the side it meets), as the path tracer's camera rays do. Throws UsageError for image
/// sizes outside 1..16384.
PrimaryHits cast_primary_rays(const RayCaster& caster, const std::vector<Patch>& patches, const PictureCamera& camera,
                              int width, int height);

/// Exitance albedo * irradiance + Patch::emitted per pixel (black where nothing is hit), exposed so that the 95th
/// percentile of the first image's luminance maps to 0.8 before a Reinhard tone map and sRGB encoding; the
/// same exposure for every image so that they compare. Returns the images, in the order given.
std::vector<Image> tone_mapped_pictures(const PrimaryHits& hits, const std::vector<Patch>& patches,
                                        const std::vector<std::vector<glm::vec3>>& irradiance_per_pixel);

/// An error map: log2 of the candidate's luminance over the reference's, -2 (blue, too dark) through 0
/// (white) to +2 (red, too bright); black where nothing is hit or both are 0.
Image error_picture(const PrimaryHits& hits, const std::vector<glm::vec3>& reference,
                    const std::vector<glm::vec3>& candidate);

/// Images of equal height side by side, separated by a few dark pixels.
Image side_by_side(const std::vector<Image>& images);

/// The faces of a scene as a picture sees them. A face is the pixels whose patches share a node, a material, a
/// normal (the side seen) and a plane. Pixels that see nothing, an emitter, or a surface behind the back of a
/// one-sided one are in none (-1), and so are those on a face's outline (a neighbour of the 8 in another face or
/// none): a path tracer's pixel there mixes what lies on both sides.
struct PictureRegions {
  std::vector<std::string> names;  ///< "NODE, MATERIAL, facing +y at y=0.000" (non-axis normals as a vector)
  std::vector<int> of_pixel;       ///< per pixel: index into names, or -1
};

PictureRegions picture_regions(const Scene& scene, const std::vector<Patch>& patches, const PrimaryHits& hits);

/// A candidate image against a (path-traced, noisy) reference image, both linear radiance per pixel, compared in
/// square blocks of pixels: a block is the mean of its pixels in the region compared, and it counts when at least
/// half of its pixels are.
struct ImageMetrics {
  /// sqrt(mean over blocks and channels of (candidate - reference)^2) / the mean of the reference.
  double relative_rmse = 0.0;
  /// The part of it the reference's own noise explains: sqrt(mean of the blocks' variance) / the reference's mean.
  double reference_noise = 0.0;
  /// The relative RMSE with that noise taken out: sqrt(max(0, MSE - noise variance)) / mean.
  double relative_rmse_denoised = 0.0;
  /// Pearson correlation of the blocks' channel means (scale-free).
  double correlation = 0.0;
  /// The candidate's sum over blocks and channels over the reference's.
  double mean_ratio = 0.0;
  std::size_t blocks = 0;
};

struct ImageComparison {
  ImageMetrics whole;                 ///< every pixel in a region
  std::vector<ImageMetrics> regions;  ///< per region of PictureRegions; blocks = 0 where none counts
};

/// Throws UsageError when the sizes disagree with width x height or the block is outside 1..64.
ImageComparison compare_images(const std::vector<glm::vec3>& reference,
                               const std::vector<glm::vec3>& reference_variance,
                               const std::vector<glm::vec3>& candidate, const PictureRegions& regions, int width,
                               int height, int block);

/// The exposure that maps the 95th percentile of the luminance of the pixels in a region to 4 (0.8 after the
/// Reinhard tone map), 1 where they are all black.
float picture_exposure(const std::vector<glm::vec3>& radiance, const std::vector<int>& region_of_pixel);

/// Linear radiance times the exposure, Reinhard-mapped and sRGB-encoded.
Image tone_mapped(const std::vector<glm::vec3>& radiance, int width, int height, float exposure);

}  // namespace irvol
