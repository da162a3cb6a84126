// A device's achievable memory bandwidth: a copy kernel between two buffers, the denominator of the
// benchmark's roofline fractions (irvol-bench).
#pragma once
#include <cstddef>
#include <memory>

#include "irvol/device.hpp"

namespace irvol {

class DeviceCopy {
 public:
  /// Two buffers of `cells` 16-byte cells on `device` (UsageError when they cannot fit), and one copy to
  /// warm up (first touch of the pages, kernel compilation).
  DeviceCopy(const Device& device, std::size_t cells);
  /// Copies one buffer into the other and waits for it.
  void run();
  /// Bytes one run moves: every cell read and written once.
  double bytes_moved() const { return 2.0 * 16.0 * static_cast<double>(cells_); }

 private:
  Device device_;
  std::size_t cells_;
  struct Buffers;
  std::shared_ptr<Buffers> buffers_;
};

}  // namespace irvol
