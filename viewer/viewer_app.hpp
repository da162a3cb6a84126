// The interactive viewer: a GLFW window, the volume running continuously, the shared renderer, and a Dear ImGui
// panel to change lights, engine, kernel, grid and views at run time.
#pragma once
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "camera.hpp"
#include "irvol/volume.hpp"
#include "renderer.hpp"

namespace irvol::viewer {

/// What the viewer starts with and how it runs.
struct ViewerConfig {
  int width = 1024;
  int height = 768;
  int updates_per_frame = 1;      ///< the thesis ran up to 9
  int frames = 0;                 ///< scripted run: render this many frames, then exit (0: until the window closes)
  std::string screenshot;         ///< scripted run: write the last frame here (PNG)
  bool screenshot_panel = false;  ///< screenshots show the whole window, panel included, not just the render
  int resolution = 64;            ///< shown in the panel, where it can be changed
  RenderSettings settings;
  Camera camera;
  std::string shader_dir;  ///< GLSL sources from this folder instead of the embedded copies (empty: embedded)
  /// The light reaches the texture by the host copy even where the device could share the window's OpenGL
  /// context (VolumeUpload's override).
  bool force_host_copy = false;
  /// The options the interop path opens the device with, shared with the window's context (the executable's).
  DeviceOptions device_options;
  /// Makes a new volume of the same scene with `setup` (another resolution: it voxelizes again); the viewer then
  /// sets its lights.
  std::function<Volume(const VolumeSetup& setup)> rebuild;
  /// The selected light roams the scene on a path from the first frame (the panel's "roam").
  bool roaming = false;
  /// The scene posed at an animation time (its file's animations; null for a scene without any). The panel plays,
  /// pauses, scrubs, speeds and loops them; each frame whose pose changed moves the volume (Volume::update_geometry).
  std::function<Scene(double time)> pose;
  double start_time = 0.0;  ///< the animation time of the first frame
  /// Play from the first frame; scripted runs (frames > 0) step 1/30 s of animation time a frame.
  bool play = false;
};

/// What a run measured, for the command line's summary.
struct ViewerReport {
  int frames = 0;
  double mean_frame_ms = 0.0;
  double mean_simulate_ms = 0.0;
  double mean_read_ms = 0.0;
  double mean_upload_ms = 0.0;
  double mean_render_ms = 0.0;
  std::string transfer_path;    ///< the upload's description
  std::string transfer_reason;  ///< why that path runs (UploadChoice::reason)
  std::string gl;
  std::string sources;            ///< the source model at the end ("lights", "surfaces")
  std::size_t surface_cells = 0;  ///< with surfaces at the end
  int direct_frames = 0;          ///< frames that computed the surfaces' direct light (their lights changed)
  double mean_direct_ms = 0.0;    ///< direct light per such frame (SurfaceSources::direct_seconds)
  int gathers = 0;                ///< feedbacks from the volume to the surface cells, over the run
  double mean_gather_ms = 0.0;    ///< per gather, hold_in included
  double reflected_power = 0.0;   ///< SurfaceSources::reflected_power at the end
  bool gather = false;            ///< the gather volume was shown at the end
  int gather_bounces = 0;         ///< its bounces over the run
  double mean_bounce_ms = 0.0;    ///< per bounce, the field's projection included
  float last_change = 0.0f;       ///< the last bounce's relative change of the radiosity
  int geometry_updates = 0;       ///< frames that moved the geometry (an animation played, a node moved)
  double mean_geometry_ms = 0.0;  ///< Volume::update_geometry per such frame
  double animation_time = 0.0;    ///< where the animations stood at the end
};

/// Throws GraphicsError with the reason when no window can be opened (no X display), before any other work.
void require_display();

/// Opens the window and runs until it is closed (or `config.frames` frames). Throws GraphicsError with the
/// reason when there is no display or no OpenGL 3.3 context.
ViewerReport run_viewer(Volume volume, ViewerConfig config);

}  // namespace irvol::viewer
