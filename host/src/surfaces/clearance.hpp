// The clearance field on the device (kernels/clearance.cl, docs/method.md section 14): per cell the Chebyshev
// distance in cells to the nearest cell that is not open, at most kClearanceMax, and 0 at a cell that is not open
// (cells outside the grid count as open). Every cell within d - 1 cells of an open cell of clearance d is open, so a
// march can cross that box in one jump to the state it would reach cell by cell (march.clh's first_hit_clear).
#pragma once
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "cl/device_impl.hpp"
#include "cl/typed_kernel.hpp"
#include "irvol/grid.hpp"

namespace irvol {

/// The largest clearance kept: the longest jump is kClearanceMax - 1 cells along each axis. Each pass reads
/// 2 kClearanceMax + 1 cells.
constexpr int kClearanceMax = 16;

/// kernels/clearance.cl's build options.
std::string clearance_build_options();

class ClearanceField {
 public:
  ClearanceField() = default;
  /// Buffers for a grid of `dims` (the field itself undefined until compute()).
  ClearanceField(Device::Impl& impl, const glm::ivec3& dims);

  /// The field from `solid` (the device's mask, one byte per cell, nonzero where not open) over the whole grid.
  void compute(Device::Impl& impl, const cl::Buffer& solid);
  /// The field again after the mask changed only inside `changed`: recomputed in those boxes grown by
  /// kClearanceMax (beyond them no cell's distance can have changed), so that it equals compute()'s.
  void update(Device::Impl& impl, const cl::Buffer& solid, const std::vector<CellBox>& changed);

  const cl::Buffer& buffer() const { return field_.get(); }
  std::vector<std::uint8_t> download(Device::Impl& impl) const;
  std::size_t bytes() const { return field_.bytes() + along_x_.bytes() + along_xy_.bytes(); }

 private:
  void passes(Device::Impl& impl, const cl::Buffer& solid, const std::vector<CellBox>& boxes);

  glm::ivec3 dims_{0};
  DeviceBuffer<cl_uchar> along_x_, along_xy_, field_;  // the first two passes' results, kept for updates
  TypedKernel<cl::Buffer, cl::Buffer, cl_int, cl_int, cl_int, cl_int, cl_int, cl_int, cl_int, cl_int, cl_int, cl_int,
              cl_int>
      pass_;
};

}  // namespace irvol
