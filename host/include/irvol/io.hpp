// Output files, always written atomically: to a temporary name in the same directory, then renamed, so a
// reader never sees half a file and a failed write leaves the previous file intact.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace irvol {

/// Writes `bytes` to `path` atomically. Throws IoError naming the path.
void write_file_atomic(const std::filesystem::path& path, const std::string& bytes);

/// NumPy .npy (format version 1.0, C order, little endian) of float32 / uint8 / int32 data.
std::string npy_bytes(const std::vector<float>& data, const std::vector<std::size_t>& shape);
std::string npy_bytes(const std::vector<std::uint8_t>& data, const std::vector<std::size_t>& shape);
std::string npy_bytes(const std::vector<std::int32_t>& data, const std::vector<std::size_t>& shape);

/// An 8-bit RGB image (row 0 at the top).
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;  ///< width * height * 3
};

/// PNG encoding of an image (stb_image_write).
std::string png_bytes(const Image& image);

/// The 8-bit sRGB encoding of a linear value, clamped to [0, 1] first.
std::uint8_t srgb_byte(float linear);

/// Creates `dir` (and parents) and checks that files can be created in it; throws IoError otherwise.
void ensure_writable_directory(const std::filesystem::path& dir);

}  // namespace irvol
