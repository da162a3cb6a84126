// A kernel whose argument list is written once, as the template's types, in the kernel's order: bind() sets
// them all at once, so no launch sets arguments by position and a wrong type or count does not compile.
#pragma once
#include <string>
#include <utility>

#include "cl/opencl.hpp"

namespace irvol {

template <class... Args>
class TypedKernel {
 public:
  TypedKernel() = default;
  TypedKernel(const cl::Program& program, const char* name) : kernel_(program, name) {}

  /// Sets every argument of the kernel.
  void bind(const Args&... args) {
    cl_uint index = 0;
    (kernel_.setArg(index++, args), ...);
  }
  const cl::Kernel& get() const { return kernel_; }
  explicit operator bool() const { return kernel_() != nullptr; }

 private:
  cl::Kernel kernel_;
};

}  // namespace irvol
