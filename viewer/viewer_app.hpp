// The interactive viewer: a GLFW window, the simulation running continuously, the shared renderer, and a Dear
// ImGui panel to change lights, kernel, grid and views at run time.
#pragma once
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "camera.hpp"
#include "irvol/directional.hpp"
#include "irvol/simulation.hpp"
#include "irvol/surface_sources.hpp"
#include "renderer.hpp"

namespace irvol::viewer {

/// A volume ready to show: the scene, its grid and solid mask, and the device-resident simulation.
struct ViewerVolume {
  Scene scene;
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  std::unique_ptr<Simulation> simulation;
  /// The emissive surfaces' pieces for this grid (direct_lights()' Emitter entries): the sources hold them beside
  /// the scene's punctual lights (scene.lights), which are the ones the panel edits.
  std::vector<Light> emitters;
  /// The surfaces model's surface cells for this grid; null until that model is first chosen.
  std::unique_ptr<SurfaceSources> surfaces;
  /// The model the simulation holds now (surfaces: `surfaces` is set and held in it) and the bounces it runs.
  SourceModel sources = SourceModel::Lights;
  BounceOptions bounce;
  /// Gathers `surfaces` has had since its lights were last set (the command line's initial bounces).
  int gathers = 0;
  /// The directional volume (docs/method.md section 12) on the same surface cells; null until first chosen. While
  /// it is set, it is the volume shown: its bounces run instead of the diffusion's updates.
  std::unique_ptr<DirectionalVolume> directional;
};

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
  /// Makes a new volume of the same scene at another resolution (re-voxelizes), with its surface cells where
  /// `sources` is the surfaces model; lights and parameters are carried over by the viewer.
  std::function<ViewerVolume(int resolution, SourceModel sources)> rebuild;
  /// Finds the surface cells of a volume, the first time the panel switches it to the surfaces model.
  std::function<std::unique_ptr<SurfaceSources>(const ViewerVolume& volume)> make_surfaces;
  /// Makes the directional volume of a volume (its surface cells already made), the first time the panel chooses
  /// it or after a re-voxelization.
  std::function<std::unique_ptr<DirectionalVolume>(const ViewerVolume& volume)> make_directional;
  /// The selected light roams the scene on a path from the first frame (the panel's "roam").
  bool roaming = false;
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
  bool directional = false;       ///< the directional volume was shown at the end
  int directional_bounces = 0;    ///< its bounces over the run
  double mean_bounce_ms = 0.0;    ///< per bounce, the field's projection included
  float last_change = 0.0f;       ///< the last bounce's relative change of the radiosity
};

/// Throws GraphicsError with the reason when no window can be opened (no X display), before any other work.
void require_display();

/// Opens the window and runs until it is closed (or `config.frames` frames). Throws GraphicsError with the
/// reason when there is no display or no OpenGL 3.3 context.
ViewerReport run_viewer(ViewerVolume volume, ViewerConfig config);

}  // namespace irvol::viewer
