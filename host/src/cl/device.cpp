#include <sys/mman.h>

#include <algorithm>
#include <cstdlib>
#include <functional>
#include <sstream>
#include <vector>

#include "cl/device_impl.hpp"

namespace irvol {

std::string cl_error_name(cl_int code) {
  switch (code) {
#define IRVOL_CL_CODE(c) \
  case c:                \
    return #c;
    IRVOL_CL_CODE(CL_SUCCESS)
    IRVOL_CL_CODE(CL_DEVICE_NOT_FOUND)
    IRVOL_CL_CODE(CL_DEVICE_NOT_AVAILABLE)
    IRVOL_CL_CODE(CL_COMPILER_NOT_AVAILABLE)
    IRVOL_CL_CODE(CL_MEM_OBJECT_ALLOCATION_FAILURE)
    IRVOL_CL_CODE(CL_OUT_OF_RESOURCES)
    IRVOL_CL_CODE(CL_OUT_OF_HOST_MEMORY)
    IRVOL_CL_CODE(CL_PROFILING_INFO_NOT_AVAILABLE)
    IRVOL_CL_CODE(CL_MEM_COPY_OVERLAP)
    IRVOL_CL_CODE(CL_IMAGE_FORMAT_MISMATCH)
    IRVOL_CL_CODE(CL_IMAGE_FORMAT_NOT_SUPPORTED)
    IRVOL_CL_CODE(CL_BUILD_PROGRAM_FAILURE)
    IRVOL_CL_CODE(CL_MAP_FAILURE)
    IRVOL_CL_CODE(CL_MISALIGNED_SUB_BUFFER_OFFSET)
    IRVOL_CL_CODE(CL_EXEC_STATUS_ERROR_FOR_EVENTS_IN_WAIT_LIST)
    IRVOL_CL_CODE(CL_COMPILE_PROGRAM_FAILURE)
    IRVOL_CL_CODE(CL_LINKER_NOT_AVAILABLE)
    IRVOL_CL_CODE(CL_LINK_PROGRAM_FAILURE)
    IRVOL_CL_CODE(CL_DEVICE_PARTITION_FAILED)
    IRVOL_CL_CODE(CL_KERNEL_ARG_INFO_NOT_AVAILABLE)
    IRVOL_CL_CODE(CL_INVALID_VALUE)
    IRVOL_CL_CODE(CL_INVALID_DEVICE_TYPE)
    IRVOL_CL_CODE(CL_INVALID_PLATFORM)
    IRVOL_CL_CODE(CL_INVALID_DEVICE)
    IRVOL_CL_CODE(CL_INVALID_CONTEXT)
    IRVOL_CL_CODE(CL_INVALID_QUEUE_PROPERTIES)
    IRVOL_CL_CODE(CL_INVALID_COMMAND_QUEUE)
    IRVOL_CL_CODE(CL_INVALID_HOST_PTR)
    IRVOL_CL_CODE(CL_INVALID_MEM_OBJECT)
    IRVOL_CL_CODE(CL_INVALID_IMAGE_FORMAT_DESCRIPTOR)
    IRVOL_CL_CODE(CL_INVALID_IMAGE_SIZE)
    IRVOL_CL_CODE(CL_INVALID_SAMPLER)
    IRVOL_CL_CODE(CL_INVALID_BINARY)
    IRVOL_CL_CODE(CL_INVALID_BUILD_OPTIONS)
    IRVOL_CL_CODE(CL_INVALID_PROGRAM)
    IRVOL_CL_CODE(CL_INVALID_PROGRAM_EXECUTABLE)
    IRVOL_CL_CODE(CL_INVALID_KERNEL_NAME)
    IRVOL_CL_CODE(CL_INVALID_KERNEL_DEFINITION)
    IRVOL_CL_CODE(CL_INVALID_KERNEL)
    IRVOL_CL_CODE(CL_INVALID_ARG_INDEX)
    IRVOL_CL_CODE(CL_INVALID_ARG_VALUE)
    IRVOL_CL_CODE(CL_INVALID_ARG_SIZE)
    IRVOL_CL_CODE(CL_INVALID_KERNEL_ARGS)
    IRVOL_CL_CODE(CL_INVALID_WORK_DIMENSION)
    IRVOL_CL_CODE(CL_INVALID_WORK_GROUP_SIZE)
    IRVOL_CL_CODE(CL_INVALID_WORK_ITEM_SIZE)
    IRVOL_CL_CODE(CL_INVALID_GLOBAL_OFFSET)
    IRVOL_CL_CODE(CL_INVALID_EVENT_WAIT_LIST)
    IRVOL_CL_CODE(CL_INVALID_EVENT)
    IRVOL_CL_CODE(CL_INVALID_OPERATION)
    IRVOL_CL_CODE(CL_INVALID_GL_OBJECT)
    IRVOL_CL_CODE(CL_INVALID_BUFFER_SIZE)
    IRVOL_CL_CODE(CL_INVALID_MIP_LEVEL)
    IRVOL_CL_CODE(CL_INVALID_GLOBAL_WORK_SIZE)
    IRVOL_CL_CODE(CL_INVALID_PROPERTY)
    IRVOL_CL_CODE(CL_INVALID_IMAGE_DESCRIPTOR)
    IRVOL_CL_CODE(CL_INVALID_COMPILER_OPTIONS)
    IRVOL_CL_CODE(CL_INVALID_LINKER_OPTIONS)
    IRVOL_CL_CODE(CL_INVALID_DEVICE_PARTITION_COUNT)
    IRVOL_CL_CODE(CL_INVALID_PIPE_SIZE)
    IRVOL_CL_CODE(CL_INVALID_DEVICE_QUEUE)
#undef IRVOL_CL_CODE
    case -1001:
      return "CL_PLATFORM_NOT_FOUND_KHR";
    default:
      return "CL error " + std::to_string(code);
  }
}

void rethrow_cl_error(const cl::Error& e, const std::string& context) {
  std::string text = std::string(e.what()) + ": " + cl_error_name(e.err());
  if (!context.empty()) text += " (" + context + ")";
  throw DeviceError(text);
}

namespace {

std::string device_type_name(cl_device_type type) {
  if (type & CL_DEVICE_TYPE_GPU) return "GPU";
  if (type & CL_DEVICE_TYPE_CPU) return "CPU";
  if (type & CL_DEVICE_TYPE_ACCELERATOR) return "accelerator";
  if (type & CL_DEVICE_TYPE_CUSTOM) return "custom";
  return "other";
}

bool has_extension(const std::string& extensions, const std::string& name) {
  std::istringstream words(extensions);
  std::string word;
  while (words >> word) {
    if (word == name) return true;
  }
  return false;
}

DeviceInfo describe(const cl::Platform& platform, const cl::Device& device, int platform_index, int device_index) {
  DeviceInfo info;
  info.platform_index = platform_index;
  info.device_index = device_index;
  info.platform_name = platform.getInfo<CL_PLATFORM_NAME>();
  info.platform_version = platform.getInfo<CL_PLATFORM_VERSION>();
  info.name = device.getInfo<CL_DEVICE_NAME>();
  info.vendor = device.getInfo<CL_DEVICE_VENDOR>();
  const cl_device_type type = device.getInfo<CL_DEVICE_TYPE>();
  info.type = device_type_name(type);
  info.is_gpu = (type & CL_DEVICE_TYPE_GPU) != 0;
  info.device_version = device.getInfo<CL_DEVICE_VERSION>();
  info.driver_version = device.getInfo<CL_DRIVER_VERSION>();
  info.opencl_c_version = device.getInfo<CL_DEVICE_OPENCL_C_VERSION>();
  info.compute_units = device.getInfo<CL_DEVICE_MAX_COMPUTE_UNITS>();
  info.global_mem_bytes = device.getInfo<CL_DEVICE_GLOBAL_MEM_SIZE>();
  info.max_alloc_bytes = device.getInfo<CL_DEVICE_MAX_MEM_ALLOC_SIZE>();
  info.max_work_group_size = device.getInfo<CL_DEVICE_MAX_WORK_GROUP_SIZE>();
  info.global_mem_cache_bytes = device.getInfo<CL_DEVICE_GLOBAL_MEM_CACHE_SIZE>();
  info.preferred_float_vector_width = device.getInfo<CL_DEVICE_PREFERRED_VECTOR_WIDTH_FLOAT>();
  info.is_pocl = info.platform_name == "Portable Computing Language";
  info.is_llvmpipe = info.platform_name == "rusticl" && info.name.rfind("llvmpipe", 0) == 0;
  const std::string extensions = device.getInfo<CL_DEVICE_EXTENSIONS>();
  info.gl_sharing = has_extension(extensions, "cl_khr_gl_sharing");
  info.fp16 = has_extension(extensions, "cl_khr_fp16");
  info.fp64 = has_extension(extensions, "cl_khr_fp64");
  // OpenCL 2.x makes 3D image writes core; 3.0 makes them optional again, so only trust the extension there.
  const bool images = device.getInfo<CL_DEVICE_IMAGE_SUPPORT>() != CL_FALSE;
  info.image_support = images;
  info.image_max_buffer_texels = images ? device.getInfo<CL_DEVICE_IMAGE_MAX_BUFFER_SIZE>() : 0;
  const bool cl2x = info.device_version.rfind("OpenCL 2.", 0) == 0;
  info.image3d_writes = images && (has_extension(extensions, "cl_khr_3d_image_writes") || cl2x);
  return info;
}

std::vector<cl::Platform> platforms_or_throw() {
  std::vector<cl::Platform> platforms;
  try {
    cl::Platform::get(&platforms);
  } catch (const cl::Error& e) {
    if (e.err() == -1001 /* CL_PLATFORM_NOT_FOUND_KHR */) {
      throw DeviceError(
          "no OpenCL platform is installed (clGetPlatformIDs: CL_PLATFORM_NOT_FOUND_KHR); "
          "install an ICD such as pocl-opencl-icd");
    }
    rethrow_cl_error(e);
  }
  if (platforms.empty()) {
    throw DeviceError("no OpenCL platform is installed; install an ICD such as pocl-opencl-icd");
  }
  return platforms;
}

std::vector<cl::Device> devices_of(const cl::Platform& platform) {
  std::vector<cl::Device> devices;
  try {
    platform.getDevices(CL_DEVICE_TYPE_ALL, &devices);
  } catch (const cl::Error& e) {
    if (e.err() != CL_DEVICE_NOT_FOUND) rethrow_cl_error(e);
  }
  return devices;
}

/// One sub-device per compute unit of a CPU device, or none. A CPU runtime runs a work-group on whichever of
/// its threads is free, so from one update to the next a core mostly reads planes that another core wrote:
/// where the cores share no cache (this project's 2-core machine: 0.5 us for a cache line's round trip) the
/// light crosses between caches every update. A sub-device of one compute unit runs on one thread (PoCL binds
/// it to one worker), and a core that is given the same planes every update re-reads its own writes.
std::vector<cl::Device> core_sub_devices(cl::Device& device, const DeviceInfo& info) {
  if (info.type != "CPU" || info.compute_units < 2) return {};
  const auto partitions = device.getInfo<CL_DEVICE_PARTITION_PROPERTIES>();
  if (std::find(partitions.begin(), partitions.end(), CL_DEVICE_PARTITION_EQUALLY) == partitions.end()) return {};
  const cl_device_partition_property equally[] = {CL_DEVICE_PARTITION_EQUALLY, 1, 0};
  std::vector<cl::Device> cores;
  try {
    device.createSubDevices(equally, &cores);
  } catch (const cl::Error&) {
    return {};  // a driver that cannot partition after all: the whole device does every update
  }
  if (cores.size() < 2) return {};
  return cores;
}

/// The default device: the first GPU anywhere, else the first CPU, else the first device of any kind; {-1, -1}
/// when there is none.
DeviceSelection default_of(const std::vector<cl::Platform>& platforms) {
  for (cl_device_type wanted :
       {cl_device_type(CL_DEVICE_TYPE_GPU), cl_device_type(CL_DEVICE_TYPE_CPU), cl_device_type(CL_DEVICE_TYPE_ALL)}) {
    for (std::size_t p = 0; p < platforms.size(); ++p) {
      const auto devices = devices_of(platforms[p]);
      for (std::size_t d = 0; d < devices.size(); ++d) {
        if (devices[d].getInfo<CL_DEVICE_TYPE>() & wanted) return {static_cast<int>(p), static_cast<int>(d)};
      }
    }
  }
  return {};
}

}  // namespace

DeviceSelection default_device() {
  try {
    return default_of(platforms_or_throw());
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "listing OpenCL devices");
  }
}

std::vector<DeviceInfo> list_devices() {
  try {
    std::vector<DeviceInfo> out;
    const auto platforms = platforms_or_throw();
    for (std::size_t p = 0; p < platforms.size(); ++p) {
      const auto devices = devices_of(platforms[p]);
      for (std::size_t d = 0; d < devices.size(); ++d) {
        out.push_back(describe(platforms[p], devices[d], static_cast<int>(p), static_cast<int>(d)));
      }
    }
    return out;
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "listing OpenCL devices");
  }
}

std::string to_string(UpdateShape shape) {
  switch (shape) {
    case UpdateShape::Auto:
      return "auto";
    case UpdateShape::Runs:
      return "runs";
    case UpdateShape::Cells:
      return "cells";
  }
  return "unknown";
}

std::string to_string(LightReads reads) {
  switch (reads) {
    case LightReads::Auto:
      return "auto";
    case LightReads::Buffer:
      return "buffer";
    case LightReads::Image:
      return "image";
  }
  return "unknown";
}

UpdateShape chosen_update_shape(const DeviceInfo& info, const DeviceOptions& options) {
  if (options.update_shape != UpdateShape::Auto) return options.update_shape;
  return info.preferred_float_vector_width >= 4 ? UpdateShape::Runs : UpdateShape::Cells;
}

bool prefers_light_images(const DeviceInfo& info, const DeviceOptions& options) {
  if (chosen_update_shape(info, options) != UpdateShape::Cells) return false;
  if (options.light_reads != LightReads::Auto) return options.light_reads == LightReads::Image;
  return info.is_llvmpipe && info.image_support;
}

void DeviceOptions::validate() const {
  if (work_group_x < 0 || work_group_y < 0 || (work_group_x == 0) != (work_group_y == 0)) {
    throw UsageError("work group " + std::to_string(work_group_x) + "," + std::to_string(work_group_y) +
                     ": expected two positive sizes, or 0,0 to choose per device");
  }
  if (fault.calls_before < 0) {
    throw UsageError("fault injection after " + std::to_string(fault.calls_before) + " calls: expected 0 or more");
  }
}

Device Device::open(const DeviceSelection& selection, const DeviceOptions& options) {
  options.validate();
  try {
    const auto platforms = platforms_or_throw();
    int platform_index = -1;
    int device_index = -1;
    if (selection.platform >= 0) {
      if (selection.platform >= static_cast<int>(platforms.size())) {
        // `irvol devices` shows the platforms that have devices; the loader may hold others without any.
        std::string listed;
        for (std::size_t p = 0; p < platforms.size(); ++p) {
          if (!devices_of(platforms[p]).empty()) listed += (listed.empty() ? "" : ", ") + std::to_string(p);
        }
        throw UsageError("platform " + std::to_string(selection.platform) +
                         " does not exist: the platforms with devices, which `irvol devices` lists, are " +
                         (listed.empty() ? std::string("none") : listed) + " (the OpenCL loader knows " +
                         std::to_string(platforms.size()) + " in all)");
      }
      const auto devices = devices_of(platforms[static_cast<std::size_t>(selection.platform)]);
      const int wanted = selection.device < 0 ? 0 : selection.device;
      if (wanted >= static_cast<int>(devices.size())) {
        throw UsageError("device " + std::to_string(wanted) + " of platform " + std::to_string(selection.platform) +
                         " does not exist (it has " + std::to_string(devices.size()) + "; see `irvol devices`)");
      }
      platform_index = selection.platform;
      device_index = wanted;
    } else if (selection.device >= 0) {
      throw UsageError("--device needs --platform (or IRVOL_DEVICE=P.D)");
    } else {
      const DeviceSelection chosen = default_of(platforms);
      if (chosen.platform < 0) throw DeviceError("the installed OpenCL platforms list no device");
      platform_index = chosen.platform;
      device_index = chosen.device;
    }

    auto impl = std::make_shared<Impl>();
    impl->platform = platforms[static_cast<std::size_t>(platform_index)];
    impl->device = devices_of(impl->platform)[static_cast<std::size_t>(device_index)];
    impl->info = describe(impl->platform, impl->device, platform_index, device_index);
    impl->options = options;
    if (options.core_slabs != CoreSlabs::Off) impl->core_devices = core_sub_devices(impl->device, impl->info);
    std::vector<cl::Device> context_devices{impl->device};
    context_devices.insert(context_devices.end(), impl->core_devices.begin(), impl->core_devices.end());
    impl->context = cl::Context(context_devices);
    impl->queue = cl::CommandQueue(impl->context, impl->device, CL_QUEUE_PROFILING_ENABLE);
    for (const cl::Device& core : impl->core_devices) {
      impl->core_queues.emplace_back(impl->context, core, CL_QUEUE_PROFILING_ENABLE);
    }
    impl->inject_fault(options.fault);
    return Device(std::move(impl));
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "opening an OpenCL device");
  }
}

const DeviceInfo& Device::info() const { return impl_->info; }
const DeviceOptions& Device::options() const { return impl_->options; }

cl::Program Device::Impl::program(const std::string& source_name, const std::string& build_options) {
  const std::string source = kernel_source(source_name, options.kernel_dir);
  // The context is per device, so the device is part of the key implicitly; the driver version is kept in
  // the key so that a cache shared across sessions could never hand out a stale binary.
  const auto key =
      std::make_tuple(info.driver_version + "|" + source_name, build_options, std::hash<std::string>{}(source));
  std::lock_guard<std::mutex> lock(mutex_);
  if (auto it = programs_.find(key); it != programs_.end()) return it->second;
  cl::Program program(context, source);
  std::vector<cl::Device> targets{device};
  targets.insert(targets.end(), core_devices.begin(), core_devices.end());
  try {
    program.build(targets, build_options.c_str());
  } catch (const cl::BuildError& e) {
    std::string text = "clBuildProgram: " + cl_error_name(e.err()) + " building " + source_name + " with options '" +
                       build_options + "'";
    std::vector<std::string> shown;  // the core sub-devices repeat the whole device's log: show each log once
    for (const auto& [dev, log] : e.getBuildLog()) {
      if (std::find(shown.begin(), shown.end(), log) != shown.end()) continue;
      shown.push_back(log);
      text += "\n--- build log for " + dev.getInfo<CL_DEVICE_NAME>() + " ---\n" + log;
    }
    throw DeviceError(text);
  } catch (const cl::Error& e) {
    std::string text = "clBuildProgram: " + cl_error_name(e.err()) + " building " + source_name;
    try {
      text += "\n--- build log ---\n" + program.getBuildInfo<CL_PROGRAM_BUILD_LOG>(device);
    } catch (const cl::Error&) {
    }
    throw DeviceError(text);
  }
  programs_.emplace(key, program);
  return program;
}

void Device::Impl::inject_fault(const FaultInjection& fault) { fault_ = fault; }

void Device::Impl::maybe_fail(FaultInjection::Point point, const char* call) {
  if (fault_.point != point) return;
  if (fault_.calls_before-- > 0) return;
  fault_.point = FaultInjection::Point::None;
  throw cl::Error(fault_.code, call);
}

cl::Buffer Device::Impl::create_buffer(cl_mem_flags flags, std::size_t bytes) {
  maybe_fail(FaultInjection::Point::Allocation, "clCreateBuffer");
  if (use_huge_pages(bytes, flags)) {
    // A CPU device's buffers are host memory: the light grids of 128^3 and more span hundreds of MiB, and
    // with 4 KiB pages every row of a plane is a new page (TLB misses on each of the stencil's rows).
    // Memory aligned to 2 MiB and marked MADV_HUGEPAGE gets transparent huge pages where the kernel allows
    // them (madvise mode is Debian's default); the buffer uses it in place and frees it when released.
    const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    void* memory = std::aligned_alloc(kHugePage, rounded);
    if (memory != nullptr) {
      ::madvise(memory, rounded, MADV_HUGEPAGE);  // advice only: without huge pages the memory works as is
      try {
        cl::Buffer buffer(context, flags | CL_MEM_USE_HOST_PTR, bytes, memory);
        const cl_int status = clSetMemObjectDestructorCallback(
            buffer(), [](cl_mem, void* host) { std::free(host); }, memory);
        if (status != CL_SUCCESS) throw cl::Error(status, "clSetMemObjectDestructorCallback");
        return buffer;
      } catch (...) {
        std::free(memory);  // the buffer, if made, is released first and never touches the memory again
        throw;
      }
    }
  }
  return cl::Buffer(context, flags, bytes);
}

bool Device::Impl::can_view_buffer_as_image(cl_channel_type channel_type, std::size_t texels) const {
  if (!info.image_support || texels > info.image_max_buffer_texels) return false;
  std::vector<cl::ImageFormat> formats;
  context.getSupportedImageFormats(CL_MEM_READ_ONLY, CL_MEM_OBJECT_IMAGE1D_BUFFER, &formats);
  return std::any_of(formats.begin(), formats.end(), [&](const cl::ImageFormat& f) {
    return f.image_channel_order == CL_RGBA && f.image_channel_data_type == channel_type;
  });
}

bool Device::Impl::use_huge_pages(std::size_t bytes, cl_mem_flags flags) const {
  // PoCL's CPU devices only: rusticl refuses images over a buffer in host memory (CL_INVALID_OPERATION), and
  // the light is read through such images on llvmpipe.
  if (info.type != "CPU" || !info.is_pocl || bytes < kHugePage) return false;
  if ((flags & (CL_MEM_USE_HOST_PTR | CL_MEM_ALLOC_HOST_PTR | CL_MEM_COPY_HOST_PTR)) != 0) return false;
  return options.huge_pages;
}

void Device::Impl::enqueue(const cl::Kernel& kernel, const cl::NDRange& global, const cl::NDRange& local,
                           cl::Event* event) {
  maybe_fail(FaultInjection::Point::Enqueue, "clEnqueueNDRangeKernel");
  queue.enqueueNDRangeKernel(kernel, cl::NullRange, global, local, nullptr, event);
}

void Device::Impl::enqueue_on(cl::CommandQueue& target, const cl::Kernel& kernel, const cl::NDRange& global,
                              const cl::NDRange& local, const std::vector<cl::Event>* wait, cl::Event* event) {
  maybe_fail(FaultInjection::Point::Enqueue, "clEnqueueNDRangeKernel");
  target.enqueueNDRangeKernel(kernel, cl::NullRange, global, local, wait, event);
}

namespace {
std::string mib(std::uint64_t bytes) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(1);
  out << static_cast<double>(bytes) / (1024.0 * 1024.0) << " MiB";
  return out.str();
}
}  // namespace

void Device::Impl::check_allocation(const std::string& what, std::uint64_t bytes, std::uint64_t total_bytes) const {
  if (bytes > info.max_alloc_bytes) {
    throw UsageError(what + " needs one buffer of " + mib(bytes) + " but the device '" + info.name +
                     "' allows at most " + mib(info.max_alloc_bytes) +
                     " per allocation (CL_DEVICE_MAX_MEM_ALLOC_SIZE)");
  }
  if (total_bytes > info.global_mem_bytes) {
    throw UsageError(what + " needs " + mib(total_bytes) + " of device memory but the device '" + info.name + "' has " +
                     mib(info.global_mem_bytes) + " (CL_DEVICE_GLOBAL_MEM_SIZE)");
  }
}

}  // namespace irvol
