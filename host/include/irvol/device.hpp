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
  int device_index = -1;  ///< index within its platform
  std::string platform_name;
  std::string platform_version;
  std::string name;
  std::string vendor;
  std::string type;              ///< "GPU", "CPU", "accelerator", ...
  std::string device_version;    ///< CL_DEVICE_VERSION
  std::string driver_version;    ///< CL_DRIVER_VERSION
  std::string opencl_c_version;  ///< CL_DEVICE_OPENCL_C_VERSION
  unsigned compute_units = 0;
  std::uint64_t global_mem_bytes = 0;
  std::uint64_t max_alloc_bytes = 0;
  std::size_t max_work_group_size = 0;
  std::uint64_t global_mem_cache_bytes = 0;  ///< CL_DEVICE_GLOBAL_MEM_CACHE_SIZE (0 where the driver reports none)
  /// CL_DEVICE_PREFERRED_VECTOR_WIDTH_FLOAT: 1 where the compiler vectorizes across work-items (GPUs, Mesa's
  /// llvmpipe), the SIMD width where explicit vector types are what it vectorizes (PoCL on a CPU: 16 with AVX-512).
  unsigned preferred_float_vector_width = 1;
  bool image_support = false;                 ///< CL_DEVICE_IMAGE_SUPPORT
  std::uint64_t image_max_buffer_texels = 0;  ///< CL_DEVICE_IMAGE_MAX_BUFFER_SIZE (0 without images)
  bool is_gpu = false;
  bool is_pocl = false;         ///< the Portable Computing Language platform (its kernels are compiled by clang)
  bool is_llvmpipe = false;     ///< Mesa's llvmpipe (rusticl's CPU device): its compiler vectorizes across work-items
  bool gl_sharing = false;      ///< cl_khr_gl_sharing
  bool fp16 = false;            ///< cl_khr_fp16
  bool fp64 = false;            ///< cl_khr_fp64
  bool image3d_writes = false;  ///< cl_khr_3d_image_writes (or OpenCL 2.0+ with 3D image support)
};

/// Which device to open: indices as printed by `irvol devices`; -1 means "the default".
struct DeviceSelection {
  int platform = -1;
  int device = -1;
};

/// Whether an update is split into one slab of planes per core of a CPU device (Simulation's slabs).
enum class CoreSlabs {
  Off,    ///< the whole device runs every update
  Auto,   ///< where it pays (the variant's policy decides)
  Force,  ///< every update with two planes per core, whatever its size (for tests)
};

/// How many cells one work-item of the diffusion kernel updates (kernels/diffuse.cl).
enum class UpdateShape {
  Auto,   ///< from the device's traits: runs where its preferred float vector width is 4 or more, else cells
  Runs,   ///< runs of 4 cells along x as 16-wide vectors (for compilers that vectorize explicit vector types)
  Cells,  ///< one cell per work-item, a row of a work-group's cells side by side in memory (for compilers that
          ///< vectorize across work-items, and coalescing GPUs)
};

/// "auto", "runs", "cells".
std::string to_string(UpdateShape shape);

/// How the diffusion kernel reads the light, with one cell per work-item (UpdateShape::Cells).
enum class LightReads {
  Auto,    ///< through images on llvmpipe (where they fit), from the buffer elsewhere
  Buffer,  ///< loads from the light buffer
  Image,   ///< read_imagef from a 1D image over the light buffer (UsageError where the device cannot)
};

/// "auto", "buffer", "image".
std::string to_string(LightReads reads);

/// A device call that a test can make fail as a real device would, to check that every failure ends in a
/// message naming the call.
struct FaultInjection {
  enum class Point { None, Allocation, Enqueue };
  Point point = Point::None;
  int calls_before = 0;  ///< successful calls before the failing one
  int code = 0;          ///< the OpenCL error code it fails with (CL_MEM_OBJECT_ALLOCATION_FAILURE, ...)
};

/// How an opened device runs irvol's work; everything the library would otherwise guess or read from the
/// environment. The executables fill it from their environment (host/env/environment.hpp).
struct DeviceOptions {
  CoreSlabs core_slabs = CoreSlabs::Auto;
  /// On PoCL's CPU devices, buffers of 2 MiB and more in host memory advised for transparent huge pages.
  bool huge_pages = true;
  /// The work-group (x, y) of the update kernels; 0 chooses per device.
  int work_group_x = 0;
  int work_group_y = 0;
  /// The diffusion kernel's shape; Auto chooses per device.
  UpdateShape update_shape = UpdateShape::Auto;
  /// How the diffusion kernel reads the light with one cell per work-item; Auto chooses per device.
  LightReads light_reads = LightReads::Auto;
  /// A folder to read kernel sources from instead of the copies embedded at build time; empty for those.
  std::string kernel_dir;
  FaultInjection fault;

  /// Throws UsageError naming a bad value.
  void validate() const;
};

/// The shape the diffusion kernel takes on a device: options.update_shape, or where that is Auto, runs where the
/// device's preferred float vector width is 4 or more and cells elsewhere (docs/devices.md).
UpdateShape chosen_update_shape(const DeviceInfo& info, const DeviceOptions& options);

/// Whether one-cell work-items read the light through images where the grid fits one (LightReads::Auto: on
/// llvmpipe).
bool prefers_light_images(const DeviceInfo& info, const DeviceOptions& options);

/// Every device of every platform. Throws DeviceError when no OpenCL platform is installed.
std::vector<DeviceInfo> list_devices();

/// The device Device::open() takes when none is chosen: the first GPU of any platform, else the first CPU, else the
/// first device; {-1, -1} when there is none. Throws DeviceError when no OpenCL platform is installed.
DeviceSelection default_device();

/// An opened device: context, in-order queue and a program cache keyed by device, driver, options and
/// source hash. Cheap to copy (shared state).
class Device {
 public:
  struct Impl;
  /// Opens the selected device; the default is the first GPU of any platform, else the first CPU device,
  /// else the first device. A selection given only by platform takes that platform's first device.
  static Device open(const DeviceSelection& selection = {}, const DeviceOptions& options = {});
  const DeviceInfo& info() const;
  const DeviceOptions& options() const;
  Impl& impl() const { return *impl_; }

 private:
  explicit Device(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<Impl> impl_;
};

}  // namespace irvol
