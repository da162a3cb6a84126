// OpenEXR output through Debian's tinyexr library.
#include <cstdlib>
#include <cstring>

#include <tinyexr.h>

#include "irvol/error.hpp"
#include "renderer.hpp"

namespace irvol::viewer {

std::string exr_bytes(const HdrImage& image) {
  const std::size_t pixels = static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.height);
  if (image.width < 1 || image.height < 1 || image.rgb.size() != pixels * 3) throw IoError("EXR: bad image size");
  // EXR readers expect channels sorted by name: B, G, R.
  std::vector<float> planes[3];
  for (auto& plane : planes) plane.resize(pixels);
  for (std::size_t p = 0; p < pixels; ++p) {
    planes[0][p] = image.rgb[3 * p + 2];
    planes[1][p] = image.rgb[3 * p + 1];
    planes[2][p] = image.rgb[3 * p + 0];
  }
  float* plane_pointers[3] = {planes[0].data(), planes[1].data(), planes[2].data()};

  EXRImage exr_image;
  InitEXRImage(&exr_image);
  exr_image.num_channels = 3;
  exr_image.width = image.width;
  exr_image.height = image.height;
  exr_image.images = reinterpret_cast<unsigned char**>(plane_pointers);

  EXRHeader header;
  InitEXRHeader(&header);
  EXRChannelInfo channels[3];
  std::memset(channels, 0, sizeof(channels));
  const char* names[3] = {"B", "G", "R"};
  int pixel_types[3], requested_types[3];
  for (int c = 0; c < 3; ++c) {
    std::strncpy(channels[c].name, names[c], sizeof(channels[c].name) - 1);
    pixel_types[c] = TINYEXR_PIXELTYPE_FLOAT;
    requested_types[c] = TINYEXR_PIXELTYPE_HALF;
  }
  header.num_channels = 3;
  header.channels = channels;
  header.pixel_types = pixel_types;
  header.requested_pixel_types = requested_types;
  header.compression_type = TINYEXR_COMPRESSIONTYPE_ZIP;

  unsigned char* memory = nullptr;
  const char* error = nullptr;
  const std::size_t size = SaveEXRImageToMemory(&exr_image, &header, &memory, &error);
  if (size == 0 || memory == nullptr) {
    const std::string message = error != nullptr ? error : "unknown error";
    if (error != nullptr) FreeEXRErrorMessage(error);
    throw IoError("EXR encoding failed: " + message);
  }
  std::string bytes(reinterpret_cast<const char*>(memory), size);
  std::free(memory);
  return bytes;
}

}  // namespace irvol::viewer
