// How the simulation's light reaches the renderer's 3D texture each frame, and what each stage costs.
#pragma once
#include <string>

#include "irvol/simulation.hpp"
#include "renderer.hpp"

namespace irvol::viewer {

/// Wall-clock cost of the stages of one transfer, in milliseconds.
struct UploadTimings {
  double read_ms = 0.0;    ///< device to host (blocks until the queued updates have finished)
  double upload_ms = 0.0;  ///< host to texture (glTexSubImage3D, until GL has consumed the data)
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

}  // namespace irvol::viewer
