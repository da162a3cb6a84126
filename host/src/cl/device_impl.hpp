// Library-internal view of an opened device: the thin RAII layer over CLHPP.
#pragma once
#include <array>
#include <cstddef>
#include <map>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

#include "cl/opencl.hpp"
#include "irvol/device.hpp"
#include "irvol/error.hpp"

namespace irvol {

/// "CL_INVALID_WORK_GROUP_SIZE" for -54, "CL error -9999" for codes it does not know.
std::string cl_error_name(cl_int code);

/// Turns a cl::Error into a DeviceError whose text names the call and the code, plus `context` if given.
[[noreturn]] void rethrow_cl_error(const cl::Error& e, const std::string& context = {});

/// Runs `body`, turning a cl::Error it throws into a DeviceError naming the call, the code and `context`.
template <class Body>
auto with_device_errors(const char* context, Body&& body) -> decltype(body()) {
  try {
    return body();
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, context);
  }
}

/// Kernel source text for `name` (e.g. "diffuse.cl"): from `kernel_dir`/name when `kernel_dir` is not empty,
/// else the copy embedded at build time; local `#include "x.clh"` lines are expanded from the same place.
std::string kernel_source(const std::string& name, const std::string& kernel_dir = {});

struct Device::Impl {
  cl::Platform platform;
  cl::Device device;
  cl::Context context;
  cl::CommandQueue queue;  ///< in order, with profiling enabled
  DeviceInfo info;
  DeviceOptions options;
  /// On a CPU device of several compute units: one sub-device of one compute unit per core, each with its own
  /// in-order queue (profiling enabled), so that a core can be given the same part of every update
  /// (Simulation's slabs). Empty on other devices, where the driver cannot partition, or with CoreSlabs::Off.
  std::vector<cl::Device> core_devices;
  std::vector<cl::CommandQueue> core_queues;

  /// Builds (or returns from the cache) the program for `source_name` with `options` (-D defines).
  /// Build failures throw DeviceError carrying the device's build log.
  cl::Program program(const std::string& source_name, const std::string& build_options);

  /// Throws UsageError when `bytes` cannot be one allocation, or `total_bytes` exceeds global memory;
  /// `what` names the thing being allocated.
  void check_allocation(const std::string& what, std::uint64_t bytes, std::uint64_t total_bytes) const;

  /// clCreateBuffer in this context; every device buffer of the library is made here. On CPU devices,
  /// buffers of 2 MiB and more live in host memory advised for transparent huge pages (unless
  /// options.huge_pages is off, for comparison).
  cl::Buffer create_buffer(cl_mem_flags flags, std::size_t bytes);
  /// Whether create_buffer backs a buffer of `bytes` with huge-page host memory.
  bool use_huge_pages(std::size_t bytes, cl_mem_flags flags) const;
  /// Whether a read-only 1D image of `texels` RGBA texels of `channel_type` can be made over a buffer: images,
  /// CL_DEVICE_IMAGE_MAX_BUFFER_SIZE and the format's support.
  bool can_view_buffer_as_image(cl_channel_type channel_type, std::size_t texels) const;
  static constexpr std::size_t kHugePage = std::size_t(2) << 20;
  /// clEnqueueNDRangeKernel on the queue; every kernel launch of the library goes through here.
  /// With `event`, the launch's event is returned for profiling.
  void enqueue(const cl::Kernel& kernel, const cl::NDRange& global, const cl::NDRange& local = cl::NullRange,
               cl::Event* event = nullptr);
  /// clEnqueueNDRangeKernel on `target` (one of core_queues) after the events in `wait`. No global offset:
  /// PoCL specializes kernels launched without one (kernels/diffuse.cl's first_plane says why that matters).
  void enqueue_on(cl::CommandQueue& target, const cl::Kernel& kernel, const cl::NDRange& global,
                  const cl::NDRange& local, const std::vector<cl::Event>* wait, cl::Event* event);

  /// Makes the call at `fault.point` fail with `fault.code` after `fault.calls_before` more successful ones
  /// (DeviceOptions::fault arms it at Device::open).
  void inject_fault(const FaultInjection& fault);

 private:
  void maybe_fail(FaultInjection::Point point, const char* call);
  FaultInjection fault_;
  std::mutex mutex_;
  std::map<std::tuple<std::string, std::string, std::size_t>, cl::Program> programs_;
};

/// A device buffer of `count` elements of T; RAII through cl::Buffer.
template <class T>
class DeviceBuffer {
 public:
  DeviceBuffer() = default;
  DeviceBuffer(Device::Impl& dev, std::size_t count, cl_mem_flags flags = CL_MEM_READ_WRITE)
      : count_(count), buffer_(dev.create_buffer(flags, bytes_for(count))) {}
  std::size_t size() const { return count_; }
  std::size_t bytes() const { return count_ * sizeof(T); }
  const cl::Buffer& get() const { return buffer_; }
  cl::Buffer& get() { return buffer_; }

  void write(cl::CommandQueue& q, const std::vector<T>& data, std::size_t offset = 0) {
    if (data.empty()) return;
    q.enqueueWriteBuffer(buffer_, CL_TRUE, offset * sizeof(T), data.size() * sizeof(T), data.data());
  }
  /// Writes the box of cells [lo, lo + size) of a grid of `dims` cells (x fastest, `per_cell` elements a cell) from
  /// `data`, the whole grid laid out as the buffer is.
  void write_box(cl::CommandQueue& q, const std::vector<T>& data, const std::array<std::size_t, 3>& dims,
                 std::size_t per_cell, const std::array<std::size_t, 3>& lo, const std::array<std::size_t, 3>& size) {
    if (size[0] == 0 || size[1] == 0 || size[2] == 0) return;
    const std::size_t cell = per_cell * sizeof(T);
    const std::array<std::size_t, 3> origin = {lo[0] * cell, lo[1], lo[2]};
    const std::array<std::size_t, 3> region = {size[0] * cell, size[1], size[2]};
    const std::size_t row = dims[0] * cell, slice = row * dims[1];
    q.enqueueWriteBufferRect(buffer_, CL_TRUE, origin, origin, region, row, slice, row, slice, data.data());
  }
  /// Sets the box of cells [lo, lo + size) of a grid of `dims` cells (x fastest, `per_cell` elements a cell) to
  /// `value`.
  void fill_box(cl::CommandQueue& q, const T& value, const std::array<std::size_t, 3>& dims, std::size_t per_cell,
                const std::array<std::size_t, 3>& lo, const std::array<std::size_t, 3>& size) {
    if (size[0] == 0 || size[1] == 0 || size[2] == 0) return;
    const std::vector<T> values(per_cell * size[0] * size[1] * size[2], value);
    const std::size_t cell = per_cell * sizeof(T);
    const std::array<std::size_t, 3> origin = {lo[0] * cell, lo[1], lo[2]};
    const std::array<std::size_t, 3> region = {size[0] * cell, size[1], size[2]};
    const std::array<std::size_t, 3> host_origin = {0, 0, 0};
    q.enqueueWriteBufferRect(buffer_, CL_TRUE, origin, host_origin, region, dims[0] * cell, dims[0] * cell * dims[1],
                             size[0] * cell, size[0] * cell * size[1], values.data());
  }
  std::vector<T> read(cl::CommandQueue& q) const {
    std::vector<T> out(count_);
    if (count_ != 0) q.enqueueReadBuffer(buffer_, CL_TRUE, 0, bytes(), out.data());
    return out;
  }
  void fill(cl::CommandQueue& q, const T& value) {
    if (count_ != 0) q.enqueueFillBuffer(buffer_, value, 0, bytes());
  }

 private:
  // OpenCL refuses zero-sized buffers; keep one element so empty inputs stay valid.
  static std::size_t bytes_for(std::size_t count) { return (count == 0 ? 1 : count) * sizeof(T); }
  std::size_t count_ = 0;
  cl::Buffer buffer_;
};

}  // namespace irvol
