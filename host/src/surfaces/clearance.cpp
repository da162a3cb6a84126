// The clearance field on the device: kernels/clearance.cl's three passes over boxes of the grid.
#include "surfaces/clearance.hpp"

#include <string>

#include "cl/launch.hpp"

namespace irvol {
namespace {

/// The passes' first dimension is rounded up to this and taken as their work-group size: the boxes' sizes change
/// from one change of geometry to the next, and PoCL compiles a kernel per work-group size.
constexpr std::size_t kGroup = 64;

}  // namespace

std::string clearance_build_options() { return "-DCLEARANCE_MAX=" + std::to_string(kClearanceMax); }

ClearanceField::ClearanceField(Device::Impl& impl, const glm::ivec3& dims) : dims_(dims) {
  const std::size_t cells =
      static_cast<std::size_t>(dims.x) * static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(dims.z);
  along_x_ = DeviceBuffer<cl_uchar>(impl, cells);
  along_xy_ = DeviceBuffer<cl_uchar>(impl, cells);
  field_ = DeviceBuffer<cl_uchar>(impl, cells);
  pass_ = decltype(pass_)(impl.program("clearance.cl", clearance_build_options()), "clearance_pass");
}

void ClearanceField::compute(Device::Impl& impl, const cl::Buffer& solid) { passes(impl, solid, {whole_grid(dims_)}); }

void ClearanceField::update(Device::Impl& impl, const cl::Buffer& solid, const std::vector<CellBox>& changed) {
  // Each pass over a box reads the previous pass (or the mask) up to kClearanceMax cells beyond it along its axis:
  // there the previous pass is already up to date (every box's pass runs before the next pass), or the values
  // cannot have changed.
  passes(impl, solid, grown_and_merged(changed, kClearanceMax, dims_));
}

void ClearanceField::passes(Device::Impl& impl, const cl::Buffer& solid, const std::vector<CellBox>& boxes) {
  const cl::Buffer* inputs[3] = {&solid, &along_x_.get(), &along_xy_.get()};
  const cl::Buffer* outputs[3] = {&along_x_.get(), &along_xy_.get(), &field_.get()};
  for (int axis = 0; axis < 3; ++axis) {
    for (const CellBox& b : boxes) {
      if (b.empty()) continue;
      const glm::ivec3 size = b.hi - b.lo + glm::ivec3(1);
      pass_.bind(*inputs[axis], *outputs[axis], dims_.x, dims_.y, dims_.z, axis, axis == 0 ? 1 : 0, b.lo.x, b.lo.y,
                 b.lo.z, size.x, size.y, size.z);
      impl.enqueue(pass_.get(), cl::NDRange(round_up(b.cell_count(), kGroup)), cl::NDRange(kGroup));
    }
  }
}

std::vector<std::uint8_t> ClearanceField::download(Device::Impl& impl) const {
  const std::vector<cl_uchar> v = field_.read(impl.queue);
  return std::vector<std::uint8_t>(v.begin(), v.end());
}

}  // namespace irvol
