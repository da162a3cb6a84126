// OpenCL device listing and selection. No OpenCL types appear here; the library's internals reach the
// context, queue and program cache through Device::impl().
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace irvol {

/// What irvol needs to know about one OpenCL device.
struct DeviceInfo {
  int platform_index = -1;
  int device_index = -1;          ///< index within its platform
  std::string platform_name;
  std::string platform_version;
  std::string name;
  std::string vendor;
  std::string type;               ///< "GPU", "CPU", "accelerator", ...
  std::string device_version;     ///< CL_DEVICE_VERSION
  std::string driver_version;     ///< CL_DRIVER_VERSION
  std::string opencl_c_version;   ///< CL_DEVICE_OPENCL_C_VERSION
  unsigned compute_units = 0;
  std::uint64_t global_mem_bytes = 0;
  std::uint64_t max_alloc_bytes = 0;
  std::size_t max_work_group_size = 0;
  std::uint64_t global_mem_cache_bytes = 0;  ///< CL_DEVICE_GLOBAL_MEM_CACHE_SIZE (0 where the driver reports none)
  bool is_gpu = false;
  bool is_pocl = false;           ///< the Portable Computing Language platform (its kernels are compiled by clang)
  bool gl_sharing = false;        ///< cl_khr_gl_sharing
  bool fp16 = false;              ///< cl_khr_fp16
  bool fp64 = false;              ///< cl_khr_fp64
  bool image3d_writes = false;    ///< cl_khr_3d_image_writes (or OpenCL 2.0+ with 3D image support)
};

/// Which device to open: indices as printed by `irvol devices`; -1 means "the default".
struct DeviceSelection {
  int platform = -1;
  int device = -1;
};

/// Every device of every platform. Throws DeviceError when no OpenCL platform is installed.
std::vector<DeviceInfo> list_devices();

/// Reads IRVOL_DEVICE=P.D (or P) from the environment; returns defaults when unset. Throws UsageError on junk.
DeviceSelection device_selection_from_env();

/// An opened device: context, in-order queue and a program cache keyed by device, driver, options and
/// source hash. Cheap to copy (shared state).
class Device {
 public:
  struct Impl;
  /// Opens the selected device; the default is the first GPU of any platform, else the first CPU device,
  /// else the first device. A selection given only by platform takes that platform's first device.
  static Device open(const DeviceSelection& selection = {});
  const DeviceInfo& info() const;
  Impl& impl() const { return *impl_; }

 private:
  explicit Device(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<Impl> impl_;
};

}  // namespace irvol
