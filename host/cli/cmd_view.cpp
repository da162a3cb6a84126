// irvol view: the interactive viewer (GLFW window, Dear ImGui panel); with --frames N --screenshot FILE it
// renders N frames, writes the last one and exits, for tests under Xvfb and for making figures.
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>

#include "commands.hpp"
#include "environment.hpp"
#include "irvol/error.hpp"
#include "render_options.hpp"
#include "simulation_options.hpp"
#include "typed_options.hpp"
#include "viewer_app.hpp"

namespace irvol::cli {

namespace {

struct ViewCommandOptions {
  SimulationOptions simulation;
  RenderOptions render;
  int updates_per_frame = 1;
  int frames = 0;
  std::string screenshot;
  bool screenshot_panel = false;
  bool roam = false;
  bool play = false;
};

int run_view(const ViewCommandOptions& options) {
  options.simulation.check_combinations();
  if (!options.screenshot.empty() && options.frames == 0) {
    throw UsageError("--screenshot needs --frames N (in a session, the F12 key writes screenshots)");
  }
  if (!options.screenshot.empty()) check_output_extension(options.screenshot, "--screenshot", ".png");
  if (!options.screenshot.empty()) ensure_parent_writable(options.screenshot);

  // No display: refused before any simulation work.
  viewer::require_display();
  SimulationOptions posed = options.simulation;
  // Playing fits the grid to every pose of the animations (as --time does).
  if (options.play) posed.time = posed.time.value_or(0.0);
  Volume volume = prepare_volume(posed);
  const VolumeRun initial = run_volume(volume, options.simulation);
  std::cout << volume.summary(initial) << std::endl;

  viewer::ViewerConfig config;
  config.width = options.render.width;
  config.height = options.render.height;
  config.updates_per_frame = options.updates_per_frame;
  config.frames = options.frames;
  config.screenshot = options.screenshot;
  config.screenshot_panel = options.screenshot_panel;
  config.resolution = options.simulation.setup.resolution;
  config.settings = options.render.settings;
  config.shader_dir = env::shader_dir();
  config.force_host_copy = options.render.host_copy;
  config.device_options = env::device_options();
  config.camera = options.render.camera_for(volume.scene());
  config.roaming = options.roam;
  config.play = options.play;
  config.start_time = posed.time.value_or(0.0);
  if (!volume.scene().animations.empty()) {
    config.pose = [posed](double time) { return load_posed_scene(posed, time); };
  }
  const SimulationOptions base = posed;
  // --light stays: the scene loads as it did (its emission off where --light replaced it); the viewer then sets
  // its own lights on the new volume.
  config.rebuild = [base](const VolumeSetup& setup) {
    SimulationOptions changed = base;
    changed.setup = setup;
    return prepare_volume(changed);
  };

  const viewer::ViewerReport report =
      viewer::run_viewer(std::move(volume), config);
  std::ostringstream line;
  line << std::fixed << std::setprecision(2) << "irvol: viewed " << report.frames << " frames at " << config.width
       << "x" << config.height << ", " << options.updates_per_frame << " updates/frame: frame " << report.mean_frame_ms
       << " ms (simulate " << report.mean_simulate_ms << ", read " << report.mean_read_ms << ", upload "
       << report.mean_upload_ms << ", render " << report.mean_render_ms << ") via " << report.transfer_path << " ("
       << report.transfer_reason << "), OpenGL " << report.gl;
  if (report.sources == to_string(SourceModel::Surfaces)) {
    line << "; sources surfaces: " << report.surface_cells << " surface cells, ";
    if (report.direct_frames > 0) {
      line << "direct light " << report.mean_direct_ms << " ms in each of " << report.direct_frames << " frames, ";
    }
    line << report.gathers << " gathers in the viewer of " << report.mean_gather_ms << " ms, reflected power "
         << std::scientific << std::setprecision(4) << report.reflected_power << std::fixed << std::setprecision(2);
  }
  if (report.gather) {
    line << "; gather: " << report.gather_bounces << " bounces in the viewer of " << report.mean_bounce_ms
         << " ms, last change " << std::scientific << std::setprecision(3) << report.last_change << std::fixed
         << std::setprecision(2);
  }
  if (report.geometry_updates > 0) {
    line << "; geometry moved in " << report.geometry_updates << " frames, " << report.mean_geometry_ms
         << " ms each, animations at " << report.animation_time << " s";
  }
  if (!options.screenshot.empty()) line << ": " << options.screenshot;
  std::cout << line.str() << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_view_command(CLI::App& app) {
  auto options = std::make_shared<ViewCommandOptions>();
  CLI::App* cmd = app.add_subcommand("view", "interactive viewer: the simulation runs continuously in a window");
  options->simulation.add_to(*cmd);
  options->render.add_to(*cmd);
  add_int(*cmd, "--updates-per-frame", options->updates_per_frame, "updates run each frame (0 to 64)", 0, 64, "0 to 64")
      ->capture_default_str();
  add_int(*cmd, "--frames", options->frames, "render this many frames, then exit (scripted runs)", 0,
          std::numeric_limits<int>::max(), "0 or more (at most 2147483647)");
  cmd->add_option("--screenshot", options->screenshot, "with --frames: write the last frame to this PNG");
  cmd->add_flag("--screenshot-panel", options->screenshot_panel, "screenshots show the whole window, panel included");
  cmd->add_flag("--roam", options->roam, "the first light roams the scene on a path from the first frame");
  cmd->add_flag("--play", options->play,
                "play the scene's animations from --time (default 0) from the first frame; scripted runs step 1/30 s "
                "a frame");
  return [options] { return run_view(*options); };
}

}  // namespace irvol::cli
