// How the simulation's light reaches the renderer's 3D texture each frame, and what each stage costs: the host
// copy everywhere, or CL/GL interop (cl_khr_gl_sharing) where the device shares the OpenGL context
// (docs/interop.md).
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "gl.hpp"
#include "irvol/gl_sharing.hpp"
#include "irvol/simulation.hpp"
#include "irvol/volume.hpp"
#include "renderer.hpp"

namespace irvol::viewer {

/// Wall-clock cost of the stages of one transfer, in milliseconds.
struct UploadTimings {
  /// Host copy: device to host (blocks until the queued updates have finished). Interop: glFinish, then the
  /// OpenCL side (acquire, copy kernel, release, clFinish), also after the queued updates.
  double read_ms = 0.0;
  double upload_ms = 0.0;  ///< into the texture (glTexSubImage3D, until GL has consumed the data)
};

/// The host-copy path, used wherever OpenCL and OpenGL cannot share (PoCL, or a device without
/// cl_khr_gl_sharing): read the light buffer back to host memory, then glTexSubImage3D it into the texture.
class HostCopyUpload {
 public:
  /// Copies the light after the last update of `simulation` into `renderer`'s light texture.
  UploadTimings upload(const Simulation& simulation, Renderer& renderer);
  /// "host copy (read back + glTexSubImage3D)"
  static std::string description();

 private:
  std::vector<float> staging_;
};

/// The interop path: a pixel-unpack buffer object (PBO) of the current OpenGL context, shared with OpenCL. Each
/// upload: glFinish, Simulation::copy_light_to (acquire, copy kernel, release, clFinish), then glTexSubImage3D
/// from the PBO, a copy on the device with no host round trip. Needs the OpenGL context current for its whole
/// life, and simulations made on device() (open_device_shared_with_gl for that context).
class SharedBufferUpload {
 public:
  /// `device`: opened by open_device_shared_with_gl for the current context (UsageError otherwise).
  explicit SharedBufferUpload(Device device, LightTexels texels = LightTexels::Rgba16F);
  ~SharedBufferUpload();
  SharedBufferUpload(const SharedBufferUpload&) = delete;
  SharedBufferUpload& operator=(const SharedBufferUpload&) = delete;

  UploadTimings upload(const Simulation& simulation, Renderer& renderer);
  const Device& device() const { return device_; }
  LightTexels texels() const { return texels_; }
  /// "interop (cl_khr_gl_sharing: copy kernel into a shared PBO + glTexSubImage3D, RGBA16F)"
  static std::string description(LightTexels texels);

 private:
  Device device_;
  LightTexels texels_;
  std::size_t bytes_ = 0;
  BufferObject pixel_buffer_;
  std::unique_ptr<SharedGlBuffer> shared_;  ///< declared after the GL buffer: released before it is deleted
};

/// Which way the light reaches the texture.
enum class UploadPath { HostCopy, Interop };
/// "host copy", "interop".
std::string to_string(UploadPath path);

/// The path and why it was chosen, in words (the viewer's panel, `irvol view` and `irvol render`).
struct UploadChoice {
  UploadPath path = UploadPath::HostCopy;
  std::string reason;
};

/// The decision alone, with no OpenGL or OpenCL call: the interop path where the host copy is not forced and
/// `device` reports cl_khr_gl_sharing and is among `sharing_devices` (devices_for_gl_context() of the current
/// OpenGL context); else the host copy, the reason naming the device and, where the device has the extension but
/// does not share the context, `sharing_notes` (devices_for_gl_context's notes).
UploadChoice choose_upload_path(const DeviceInfo& device, const std::vector<DeviceInfo>& sharing_devices,
                                bool force_host_copy, const std::vector<std::string>& sharing_notes = {});

/// The current OpenGL context's native handles: EGL's when an EGL context is current (HeadlessContext), else
/// GLX's (GLFW's window on X11); Api::None when neither is.
GlContextHandles current_gl_context();

/// The upload a renderer uses, chosen once for a device and the current OpenGL context, then the same every frame.
class VolumeUpload {
 public:
  /// Chooses for `device` (a simulation's device_info()) and the current context, and with interop opens that
  /// device shared with the context (with `options`). Never throws for a device that cannot share: a failure to
  /// ask or to open falls back to the host copy, the error as the reason.
  VolumeUpload(const DeviceInfo& device, const DeviceOptions& options, bool force_host_copy,
               LightTexels texels = LightTexels::Rgba16F);
  ~VolumeUpload();
  VolumeUpload(const VolumeUpload&) = delete;
  VolumeUpload& operator=(const VolumeUpload&) = delete;

  const UploadChoice& choice() const { return choice_; }
  /// The running path's description (HostCopyUpload's or SharedBufferUpload's).
  std::string description() const;
  /// With interop: a simulation on the shared device in place of `simulation`, with its grid, solid mask,
  /// parameters, `lights` and light (visibility starts again, as after reset()); `simulation` itself with the
  /// host copy, or when the shared device cannot hold it (the choice then falls back, saying why).
  std::unique_ptr<Simulation> adopt(std::unique_ptr<Simulation> simulation, const std::vector<Light>& lights);
  /// The light of `simulation` (adopted, with interop) into `renderer`'s texture by the chosen path.
  UploadTimings upload(const Simulation& simulation, Renderer& renderer);

 private:
  void fall_back(const std::string& reason);
  UploadChoice choice_;
  HostCopyUpload host_copy_;
  std::unique_ptr<SharedBufferUpload> interop_;
};

/// Mean stage timings of `repeats` uploads by each path that runs here (the device check's measurement).
struct UploadComparison {
  int repeats = 0;
  UploadTimings host_copy;
  bool interop_ran = false;
  UploadTimings interop;
  std::string interop_reason;  ///< why interop ran or did not (the choice's reason)
};

/// Times `repeats` host copies of `simulation`'s light, then, where `upload` chose interop, `repeats` interop
/// uploads; `simulation` must be `upload.adopt()`'s. Each upload waits for its copy to finish, so the means are
/// the cost of one frame's transfer; the texture holds the light afterwards either way.
UploadComparison time_uploads(VolumeUpload& upload, const Simulation& simulation, Renderer& renderer, int repeats);

/// One line: "uploads (mean of N): host copy R + U ms; interop R + U ms" or "...; interop not run: REASON".
std::string to_string(const UploadComparison& comparison);

/// Moves the volume's diffusion to the device `upload` shares with OpenGL, where it runs interop (the gather's
/// field goes by the host copy).
void adopt_volume(Volume& volume, VolumeUpload& upload);

/// The volume into `renderer`: the diffusion's light by `upload`'s path (its visibility too, with
/// `with_visibility` where it has the extension), or the gather's field planes as the device holds them by a
/// host copy, with their c0 as the light texture where `with_mean` (the slice view shows it).
UploadTimings upload_volume(const Volume& volume, VolumeUpload& upload, Renderer& renderer, bool with_mean,
                            bool with_visibility);

/// How the renderer reads the volume: the gather's field (its lookup offset), or the diffusion's light (at the
/// reach points with surfaces sources).
void set_lookup(const Volume& volume, RenderSettings& settings);

}  // namespace irvol::viewer
