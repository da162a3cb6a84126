#include "irvol/gl_sharing.hpp"

#include <algorithm>
#include <sstream>

#include "cl/device_impl.hpp"
#include "cl/gl_sharing_impl.hpp"

namespace irvol {

std::string to_string(GlContextHandles::Api api) {
  switch (api) {
    case GlContextHandles::Api::None:
      return "none";
    case GlContextHandles::Api::Glx:
      return "GLX";
    case GlContextHandles::Api::Egl:
      return "EGL";
  }
  return "none";
}

std::size_t bytes_per_texel(LightTexels texels) { return texels == LightTexels::Rgba16F ? 8 : 16; }

namespace {

bool lists_extension(const std::string& extensions, const std::string& name) {
  std::istringstream words(extensions);
  std::string word;
  while (words >> word) {
    if (word == name) return true;
  }
  return false;
}

/// The property list naming `gl` on `platform`: the same for clGetGLContextInfoKHR and clCreateContext.
std::vector<cl_context_properties> sharing_properties(const GlContextHandles& gl, cl_platform_id platform) {
  const cl_context_properties display_property =
      gl.api == GlContextHandles::Api::Glx ? CL_GLX_DISPLAY_KHR : CL_EGL_DISPLAY_KHR;
  return {CL_GL_CONTEXT_KHR,
          reinterpret_cast<cl_context_properties>(gl.context),
          display_property,
          reinterpret_cast<cl_context_properties>(gl.display),
          CL_CONTEXT_PLATFORM,
          reinterpret_cast<cl_context_properties>(platform),
          0};
}

/// The device `platform` associates with `gl` (CL_CURRENT_DEVICE_FOR_GL_CONTEXT_KHR), or null with the reason in
/// `why`. Asks only a platform that lists cl_khr_gl_sharing (on itself or a device) and exports the query: some
/// runtimes without the extension abort in their stub of it.
cl_device_id current_device_for(const cl::Platform& platform, const std::vector<cl::Device>& devices,
                                const GlContextHandles& gl, std::string& why) {
  const std::string name = platform.getInfo<CL_PLATFORM_NAME>();
  bool listed = lists_extension(platform.getInfo<CL_PLATFORM_EXTENSIONS>(), "cl_khr_gl_sharing");
  for (const cl::Device& d : devices)
    listed = listed || lists_extension(d.getInfo<CL_DEVICE_EXTENSIONS>(), "cl_khr_gl_sharing");
  if (!listed) {
    why = name + ": no cl_khr_gl_sharing";
    return nullptr;
  }
  if (gl.api == GlContextHandles::Api::None || gl.context == nullptr || gl.display == nullptr) {
    why = name + ": no current OpenGL context to share";
    return nullptr;
  }
  const auto query = reinterpret_cast<clGetGLContextInfoKHR_fn>(
      clGetExtensionFunctionAddressForPlatform(platform(), "clGetGLContextInfoKHR"));
  if (query == nullptr) {
    why = name + ": lists cl_khr_gl_sharing but exports no clGetGLContextInfoKHR";
    return nullptr;
  }
  const std::vector<cl_context_properties> properties = sharing_properties(gl, platform());
  cl_device_id device = nullptr;
  const cl_int status =
      query(properties.data(), CL_CURRENT_DEVICE_FOR_GL_CONTEXT_KHR, sizeof(device), &device, nullptr);
  if (status != CL_SUCCESS || device == nullptr) {
    why = name + ": clGetGLContextInfoKHR(CL_CURRENT_DEVICE_FOR_GL_CONTEXT_KHR) on the " + to_string(gl.api) +
          " context: " + (status != CL_SUCCESS ? cl_error_name(status) : std::string("no device"));
    return nullptr;
  }
  return device;
}

}  // namespace

std::vector<DeviceInfo> devices_for_gl_context(const GlContextHandles& gl, std::vector<std::string>* notes) {
  const std::vector<DeviceInfo> all = list_devices();  // DeviceError when no platform is installed
  try {
    std::vector<cl::Platform> platforms;
    cl::Platform::get(&platforms);
    std::vector<DeviceInfo> sharing;
    for (std::size_t p = 0; p < platforms.size(); ++p) {
      std::vector<cl::Device> devices;
      try {
        platforms[p].getDevices(CL_DEVICE_TYPE_ALL, &devices);
      } catch (const cl::Error&) {
        continue;  // a platform without devices shares nothing
      }
      std::string why;
      const cl_device_id current = current_device_for(platforms[p], devices, gl, why);
      if (current == nullptr) {
        if (notes != nullptr) notes->push_back(why);
        continue;
      }
      for (std::size_t d = 0; d < devices.size(); ++d) {
        if (devices[d]() != current) continue;
        for (const DeviceInfo& info : all) {
          if (info.platform_index == static_cast<int>(p) && info.device_index == static_cast<int>(d))
            sharing.push_back(info);
        }
      }
    }
    return sharing;
  } catch (const cl::Error& e) {
    rethrow_cl_error(e, "asking which OpenCL devices share the OpenGL context");
  }
}

Device open_device_shared_with_gl(const DeviceSelection& selection, const GlContextHandles& gl,
                                  const DeviceOptions& options) {
  DeviceOptions unsplit = options;
  unsplit.core_slabs = CoreSlabs::Off;
  // Opened as usual (selection, options, traits), then given a context shared with `gl` before anything is built
  // or allocated in the first one.
  Device device = Device::open(selection, unsplit);
  Device::Impl& impl = device.impl();
  return with_device_errors("opening an OpenCL context shared with OpenGL", [&] {
    std::vector<cl::Device> devices;
    impl.platform.getDevices(CL_DEVICE_TYPE_ALL, &devices);
    std::string why;
    const cl_device_id current = current_device_for(impl.platform, devices, gl, why);
    if (current == nullptr) throw DeviceError(impl.info.name + " cannot share the OpenGL context: " + why);
    if (current != impl.device()) {
      const std::string other = cl::Device(current, true).getInfo<CL_DEVICE_NAME>();
      throw DeviceError(impl.info.name + " cannot share the OpenGL context: it runs on " + other);
    }
    const std::vector<cl_context_properties> properties = sharing_properties(gl, impl.platform());
    impl.context = cl::Context(impl.device, properties.data());
    impl.queue = cl::CommandQueue(impl.context, impl.device, CL_QUEUE_PROFILING_ENABLE);
    return device;
  });
}

bool shares_gl(const Device& device) {
  // Only a device with the extension can be in a shared context; PoCL crashes when asked for the properties of
  // a context made without any.
  if (!device.info().gl_sharing) return false;
  const cl_context context = device.impl().context();
  std::size_t bytes = 0;
  if (clGetContextInfo(context, CL_CONTEXT_PROPERTIES, 0, nullptr, &bytes) != CL_SUCCESS || bytes == 0) return false;
  std::vector<cl_context_properties> properties(bytes / sizeof(cl_context_properties) + 1, 0);
  if (clGetContextInfo(context, CL_CONTEXT_PROPERTIES, bytes, properties.data(), nullptr) != CL_SUCCESS) return false;
  for (std::size_t i = 0; i + 1 < properties.size() && properties[i] != 0; i += 2) {
    if (properties[i] == CL_GL_CONTEXT_KHR && properties[i + 1] != 0) return true;
  }
  return false;
}

SharedGlBuffer::SharedGlBuffer(const Device& device, unsigned gl_buffer) {
  if (!shares_gl(device)) {
    throw UsageError("OpenGL buffer " + std::to_string(gl_buffer) + ": the device " + device.info().name +
                     " was not opened shared with an OpenGL context (open_device_shared_with_gl)");
  }
  impl_ = std::make_unique<Impl>(device);
  impl_->name = gl_buffer;
  with_device_errors("sharing an OpenGL buffer with OpenCL", [&] {
    impl_->buffer = cl::BufferGL(device.impl().context, CL_MEM_WRITE_ONLY, gl_buffer);
    impl_->bytes = impl_->buffer.getInfo<CL_MEM_SIZE>();
  });
}

SharedGlBuffer::~SharedGlBuffer() = default;
SharedGlBuffer::SharedGlBuffer(SharedGlBuffer&&) noexcept = default;
SharedGlBuffer& SharedGlBuffer::operator=(SharedGlBuffer&&) noexcept = default;
unsigned SharedGlBuffer::gl_buffer() const { return impl_->name; }
std::size_t SharedGlBuffer::bytes() const { return impl_->bytes; }

}  // namespace irvol
