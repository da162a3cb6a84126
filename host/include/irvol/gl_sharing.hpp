// CL/GL sharing (cl_khr_gl_sharing): which OpenCL devices can share an OpenGL context, a device opened in an
// OpenCL context shared with one, and OpenGL buffer objects seen from OpenCL (docs/interop.md). No OpenGL or
// OpenCL types appear here: OpenGL contexts and objects are passed as their native handles and names, so the
// library needs no OpenGL headers or libraries.
#pragma once
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "irvol/device.hpp"

namespace irvol {

/// An OpenGL context to share, as native handles (what CL_GL_CONTEXT_KHR and CL_GLX_DISPLAY_KHR or
/// CL_EGL_DISPLAY_KHR take).
struct GlContextHandles {
  enum class Api { None, Glx, Egl };
  Api api = Api::None;
  void* context = nullptr;  ///< the GLXContext or EGLContext
  void* display = nullptr;  ///< the X Display* or the EGLDisplay
};

/// "none", "GLX", "EGL".
std::string to_string(GlContextHandles::Api api);

/// Which devices can share the OpenGL context `gl`: on every platform whose extensions list cl_khr_gl_sharing,
/// the device clGetGLContextInfoKHR(CL_CURRENT_DEVICE_FOR_GL_CONTEXT_KHR) names for it, if any. A platform that
/// names none, or cannot be asked, adds a line to `notes` (when given) saying why. Never throws for a platform
/// without the extension; throws DeviceError only when no OpenCL platform is installed.
std::vector<DeviceInfo> devices_for_gl_context(const GlContextHandles& gl, std::vector<std::string>* notes = nullptr);

/// Opens the device `selection` names (as Device::open does) in an OpenCL context shared with the OpenGL context
/// `gl` (CL_GL_CONTEXT_KHR, CL_GLX_DISPLAY_KHR or CL_EGL_DISPLAY_KHR, CL_CONTEXT_PLATFORM), without per-core
/// slabs (their sub-devices are not the device OpenGL names). Throws DeviceError, saying why, when that device is
/// not the one clGetGLContextInfoKHR names for `gl` or the shared context cannot be made.
Device open_device_shared_with_gl(const DeviceSelection& selection, const GlContextHandles& gl,
                                  const DeviceOptions& options = {});

/// Whether `device`'s OpenCL context was made shared with an OpenGL context (open_device_shared_with_gl).
bool shares_gl(const Device& device);

/// The texel formats Simulation::copy_light_to writes: what glTexSubImage3D(..., GL_RGBA, GL_HALF_FLOAT) or
/// (..., GL_RGBA, GL_FLOAT) reads from a pixel-unpack buffer, 8 or 16 bytes per cell.
enum class LightTexels { Rgba16F, Rgba32F };

/// Bytes per cell of `texels`.
std::size_t bytes_per_texel(LightTexels texels);

/// An OpenGL buffer object of the context `device` shares, seen from OpenCL (clCreateFromGLBuffer, write only).
/// Must be destroyed before the OpenGL buffer is deleted or its storage respecified (glBufferData).
class SharedGlBuffer {
 public:
  struct Impl;
  /// Throws UsageError when `device` does not share an OpenGL context, DeviceError when OpenCL refuses the buffer
  /// (CL_INVALID_GL_OBJECT for a name that is not a buffer with storage).
  SharedGlBuffer(const Device& device, unsigned gl_buffer);
  ~SharedGlBuffer();
  SharedGlBuffer(SharedGlBuffer&&) noexcept;
  SharedGlBuffer& operator=(SharedGlBuffer&&) noexcept;
  SharedGlBuffer(const SharedGlBuffer&) = delete;
  SharedGlBuffer& operator=(const SharedGlBuffer&) = delete;

  unsigned gl_buffer() const;
  /// The buffer's size (CL_MEM_SIZE).
  std::size_t bytes() const;
  Impl& impl() const { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace irvol
