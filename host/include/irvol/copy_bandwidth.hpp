// A device's achievable memory bandwidth: a copy kernel between two buffers, the denominator of the
// benchmark's roofline fractions (irvol-bench).
#pragma once
#include <cstddef>
#include <memory>
#include <string>

#include "irvol/device.hpp"

namespace irvol {

class DeviceCopy {
 public:
  /// Two buffers of `cells` 16-byte cells on `device` (UsageError when they cannot fit). Each way of copying
  /// (kernels/copy.cl: runs of four cells, single cells, cells read through an image where the device can) is
  /// warmed up (first touch of the pages, kernel compilation) and timed three times; run() uses the fastest.
  DeviceCopy(const Device& device, std::size_t cells);
  /// Copies one buffer into the other, the fastest way, and waits for it.
  void run();
  /// The way run() copies: "runs of 4 cells", "one cell per work-item" or "one cell per work-item, read
  /// through an image".
  const std::string& method() const;
  /// Bytes one run moves: every cell read and written once.
  double bytes_moved() const { return 2.0 * 16.0 * static_cast<double>(cells_); }

 private:
  Device device_;
  std::size_t cells_;
  struct Buffers;
  std::shared_ptr<Buffers> buffers_;
};

}  // namespace irvol
