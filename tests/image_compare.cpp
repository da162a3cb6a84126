#include "image_compare.hpp"

#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <fstream>

#include <stb_image.h>

namespace irvol::test {

Image read_png(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  Image image;
  if (bytes.empty()) return image;
  int width = 0, height = 0, channels = 0;
  unsigned char* pixels = stbi_load_from_memory(reinterpret_cast<const stbi_uc*>(bytes.data()),
                                                static_cast<int>(bytes.size()), &width, &height, &channels, 3);
  if (pixels == nullptr) return image;
  image.width = width;
  image.height = height;
  image.rgb.assign(pixels, pixels + static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3);
  stbi_image_free(pixels);
  return image;
}

ImageDifference compare_images(const Image& actual, const Image& expected, int per_pixel) {
  ImageDifference d;
  d.same_size = actual.width == expected.width && actual.height == expected.height && actual.width > 0 &&
                actual.rgb.size() == expected.rgb.size();
  if (!d.same_size) return d;
  d.diff.width = actual.width;
  d.diff.height = actual.height;
  d.diff.rgb.resize(actual.rgb.size());
  const std::size_t pixels = actual.rgb.size() / 3;
  std::size_t over = 0;
  double sum = 0.0;
  for (std::size_t p = 0; p < pixels; ++p) {
    int largest = 0;
    for (std::size_t c = 0; c < 3; ++c) {
      const int delta = std::abs(int(actual.rgb[3 * p + c]) - int(expected.rgb[3 * p + c]));
      largest = std::max(largest, delta);
      sum += delta;
      d.diff.rgb[3 * p + c] = static_cast<std::uint8_t>(std::min(255, delta * 4));
    }
    d.max_abs = std::max(d.max_abs, largest);
    if (largest > per_pixel) ++over;
  }
  d.mean_abs = sum / static_cast<double>(actual.rgb.size());
  d.fraction_over = static_cast<double>(over) / static_cast<double>(pixels);
  return d;
}

std::filesystem::path output_dir(const std::string& test_name) {
  const std::filesystem::path dir = std::filesystem::path(IRVOL_BINARY_DIR) / "test-output" / test_name;
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace irvol::test
