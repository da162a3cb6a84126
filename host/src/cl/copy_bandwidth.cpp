#include "irvol/copy_bandwidth.hpp"

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "cl/clock.hpp"
#include "cl/device_impl.hpp"
#include "cl/launch.hpp"
#include "cl/typed_kernel.hpp"

namespace irvol {

namespace {
constexpr std::size_t kGroup = 64;
constexpr std::size_t kCellBytes = 16;
constexpr std::size_t kCellsPerRun = 4;  // kernels/copy.cl's copy copies one float16 (four cells) per work-item

}  // namespace

struct DeviceCopy::Buffers {
  struct Way {
    std::string method;
    cl::Kernel kernel;
    cl::NDRange global;
  };
  cl::Buffer in, out;
  cl::Image1DBuffer in_image;
  std::vector<Way> ways;
  std::size_t fastest = 0;
};

DeviceCopy::DeviceCopy(const Device& device, std::size_t cells)
    : device_(device), cells_(cells), buffers_(std::make_shared<Buffers>()) {
  Device::Impl& dev = device_.impl();
  dev.check_allocation("the copy kernel", std::uint64_t{cells} * kCellBytes, std::uint64_t{cells} * 2 * kCellBytes);
  with_device_errors("preparing the copy kernel", [&] {
    Buffers& b = *buffers_;
    const cl::Program program = dev.program("copy.cl", "");
    b.in = dev.create_buffer(CL_MEM_READ_WRITE, cells * kCellBytes);
    b.out = dev.create_buffer(CL_MEM_READ_WRITE, cells * kCellBytes);
    const std::uint8_t zero = 0;
    dev.queue.enqueueFillBuffer(b.in, zero, 0, cells * kCellBytes);
    dev.queue.enqueueFillBuffer(b.out, zero, 0, cells * kCellBytes);

    const std::size_t runs = (cells + kCellsPerRun - 1) / kCellsPerRun;
    TypedKernel<cl::Buffer, cl::Buffer, cl_ulong> by_runs(program, "copy");
    by_runs.bind(b.in, b.out, static_cast<cl_ulong>(runs));
    b.ways.push_back({"runs of 4 cells", by_runs.get(), cl::NDRange(round_up(runs, kGroup))});
    TypedKernel<cl::Buffer, cl::Buffer, cl_ulong> by_cells(program, "copy_cells");
    by_cells.bind(b.in, b.out, static_cast<cl_ulong>(cells));
    b.ways.push_back({"one cell per work-item", by_cells.get(), cl::NDRange(round_up(cells, kGroup))});
    if (dev.can_view_buffer_as_image(CL_FLOAT, cells)) {
      b.in_image = cl::Image1DBuffer(dev.context, CL_MEM_READ_ONLY, cl::ImageFormat(CL_RGBA, CL_FLOAT), cells, b.in);
      TypedKernel<cl::Image1DBuffer, cl::Buffer, cl_ulong> through_image(program, "copy_image");
      through_image.bind(b.in_image, b.out, static_cast<cl_ulong>(cells));
      b.ways.push_back(
          {"one cell per work-item, read through an image", through_image.get(), cl::NDRange(round_up(cells, kGroup))});
    }
  });
  // Warm-up, then the best of three of each way.
  std::size_t winner = 0;
  double fastest_seconds = 0.0;
  for (std::size_t w = 0; w < buffers_->ways.size(); ++w) {
    buffers_->fastest = w;
    run();
    double best = 0.0;
    for (int repeat = 0; repeat < 3; ++repeat) {
      const auto start = std::chrono::steady_clock::now();
      run();
      const double seconds = seconds_since(start);
      best = repeat == 0 ? seconds : std::min(best, seconds);
    }
    if (w == 0 || best < fastest_seconds) {
      fastest_seconds = best;
      winner = w;
    }
  }
  buffers_->fastest = winner;
}

void DeviceCopy::run() {
  Device::Impl& dev = device_.impl();
  const Buffers::Way& way = buffers_->ways[buffers_->fastest];
  with_device_errors("running the copy kernel", [&] {
    dev.enqueue(way.kernel, way.global, cl::NDRange(kGroup));
    dev.queue.finish();
  });
}

const std::string& DeviceCopy::method() const { return buffers_->ways[buffers_->fastest].method; }

}  // namespace irvol
