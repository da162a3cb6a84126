// Library-internal view of an OpenGL buffer object shared with OpenCL (irvol/gl_sharing.hpp).
#pragma once
#include <string>
#include <utility>

#include "cl/device_impl.hpp"
#include "irvol/gl_sharing.hpp"

namespace irvol {

struct SharedGlBuffer::Impl {
  explicit Impl(Device d) : device(std::move(d)) {}
  Device device;  ///< keeps the shared context alive while the buffer exists
  cl::BufferGL buffer;
  unsigned name = 0;
  std::size_t bytes = 0;
  /// kernels/interop.cl built with `program_options` (the simulation's storage options), kept so that a copy
  /// per frame does not look the program up again.
  std::string program_options;
  cl::Program program;
};

}  // namespace irvol
