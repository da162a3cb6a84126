// Helpers for the render and viewer tests: running irvol, reading PNGs, comparing images by tolerance.
#pragma once
#include <filesystem>
#include <string>
#include "test_support.hpp"

#include "irvol/io.hpp"

namespace irvol::test {

/// Decodes a PNG file to 8-bit RGB; an image of width 0 when it cannot be read.
Image read_png(const std::filesystem::path& path);

/// How two images of the same size differ.
struct ImageDifference {
  bool same_size = false;
  double mean_abs = 0.0;       ///< mean over every channel of every pixel, 0..255
  double fraction_over = 0.0;  ///< pixels whose largest channel difference exceeds the per-pixel bound
  int max_abs = 0;
  Image diff;  ///< |a - b| per channel, amplified x4 for viewing
};

/// Compares `actual` with `expected`; `per_pixel` is the channel difference a pixel may have before it counts.
ImageDifference compare_images(const Image& actual, const Image& expected, int per_pixel);

/// A directory for this test's outputs under the build tree (kept for inspection after a failure).
std::filesystem::path output_dir(const std::string& test_name);

}  // namespace irvol::test
