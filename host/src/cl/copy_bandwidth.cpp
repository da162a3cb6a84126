#include "irvol/copy_bandwidth.hpp"

#include <cstdint>
#include <string>

#include "cl/device_impl.hpp"
#include "cl/typed_kernel.hpp"

namespace irvol {

namespace {
constexpr std::size_t kGroup = 64;
constexpr std::size_t kCellBytes = 16;
constexpr std::size_t kCellsPerRun = 4;  // kernels/copy.cl copies one float16 (four cells) per work-item
}  // namespace

struct DeviceCopy::Buffers {
  TypedKernel<cl::Buffer, cl::Buffer, cl_ulong> kernel;
  cl::Buffer in, out;
  cl::NDRange global;
};

DeviceCopy::DeviceCopy(const Device& device, std::size_t cells)
    : device_(device), cells_(cells), buffers_(std::make_shared<Buffers>()) {
  Device::Impl& dev = device_.impl();
  dev.check_allocation("the copy kernel", std::uint64_t{cells} * kCellBytes, std::uint64_t{cells} * 2 * kCellBytes);
  with_device_errors("preparing the copy kernel", [&] {
    Buffers& b = *buffers_;
    b.kernel = TypedKernel<cl::Buffer, cl::Buffer, cl_ulong>(dev.program("copy.cl", ""), "copy");
    b.in = dev.create_buffer(CL_MEM_READ_WRITE, cells * kCellBytes);
    b.out = dev.create_buffer(CL_MEM_READ_WRITE, cells * kCellBytes);
    const std::uint8_t zero = 0;
    dev.queue.enqueueFillBuffer(b.in, zero, 0, cells * kCellBytes);
    dev.queue.enqueueFillBuffer(b.out, zero, 0, cells * kCellBytes);
    const std::size_t runs = (cells + kCellsPerRun - 1) / kCellsPerRun;
    b.kernel.bind(b.in, b.out, static_cast<cl_ulong>(runs));
    b.global = cl::NDRange((runs + kGroup - 1) / kGroup * kGroup);
  });
  run();
}

void DeviceCopy::run() {
  Device::Impl& dev = device_.impl();
  with_device_errors("running the copy kernel", [&] {
    dev.enqueue(buffers_->kernel.get(), buffers_->global, cl::NDRange(kGroup));
    dev.queue.finish();
  });
}

}  // namespace irvol
