#include "volume_upload.hpp"

#include <chrono>

namespace irvol::viewer {

namespace {
double milliseconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}
}  // namespace

UploadTimings HostCopyUpload::upload(const Simulation& simulation, Renderer& renderer) {
  UploadTimings timings;
  auto started = std::chrono::steady_clock::now();
  staging_ = simulation.download_light();
  timings.read_ms = milliseconds_since(started);
  started = std::chrono::steady_clock::now();
  renderer.upload_light(staging_);
  // glTexSubImage3D may return before the copy is done; finishing here charges the copy to this stage.
  glFinish();
  timings.upload_ms = milliseconds_since(started);
  return timings;
}

std::string HostCopyUpload::description() { return "host copy (read back + glTexSubImage3D)"; }

}  // namespace irvol::viewer
