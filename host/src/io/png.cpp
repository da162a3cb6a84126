#include <algorithm>
#include <cmath>

#include <stb/stb_image_write.h>

#include "irvol/error.hpp"
#include "irvol/io.hpp"

namespace irvol {

namespace {
void append_bytes(void* context, void* data, int size) {
  auto* out = static_cast<std::string*>(context);
  out->append(static_cast<const char*>(data), static_cast<std::size_t>(size));
}
}  // namespace

std::uint8_t srgb_byte(float linear) {
  const float c = std::clamp(linear, 0.0f, 1.0f);
  const float s = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
  return static_cast<std::uint8_t>(std::lround(s * 255.0f));
}

std::string png_bytes(const Image& image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgb.size() != static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.height) * 3) {
    throw IoError("png: image of " + std::to_string(image.width) + "x" + std::to_string(image.height) +
                  " does not match its " + std::to_string(image.rgb.size()) + " bytes");
  }
  std::string out;
  if (stbi_write_png_to_func(append_bytes, &out, image.width, image.height, 3, image.rgb.data(), image.width * 3) ==
      0) {
    throw IoError("png: stb_image_write failed to encode the image");
  }
  return out;
}

}  // namespace irvol
