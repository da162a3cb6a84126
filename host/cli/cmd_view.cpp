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
};

viewer::ViewerVolume volume_from(PreparedSimulation prepared) {
  viewer::ViewerVolume volume;
  volume.scene = std::move(prepared.scene);
  volume.grid = prepared.grid;
  volume.solid = std::move(prepared.solid);
  volume.simulation = std::move(prepared.simulation);
  return volume;
}

int run_view(const ViewCommandOptions& options) {
  options.simulation.note_ignored();
  if (!options.screenshot.empty() && options.frames == 0) {
    throw UsageError("--screenshot needs --frames N (in a session, the F12 key writes screenshots)");
  }
  if (!options.screenshot.empty()) ensure_parent_writable(options.screenshot);

  // No display: refused before any simulation work.
  viewer::require_display();
  PreparedSimulation prepared = prepare_simulation(options.simulation);
  const RunReport initial = run_updates(prepared, options.simulation);
  std::cout << summary_line(prepared, options.simulation, initial) << std::endl;

  viewer::ViewerConfig config;
  config.width = options.render.width;
  config.height = options.render.height;
  config.updates_per_frame = options.updates_per_frame;
  config.frames = options.frames;
  config.screenshot = options.screenshot;
  config.screenshot_panel = options.screenshot_panel;
  config.resolution = options.simulation.resolution;
  config.settings = options.render.settings;
  config.shader_dir = env::shader_dir();
  config.force_host_copy = options.render.host_copy;
  config.device_options = env::device_options();
  config.camera = options.render.camera_for(prepared.scene);
  const SimulationOptions base = options.simulation;
  config.rebuild = [base](int resolution) {
    SimulationOptions changed = base;
    changed.resolution = resolution;
    changed.grid.reset();
    changed.lights.clear();  // the viewer sets its own lights on the new volume
    return volume_from(prepare_simulation(changed));
  };

  const viewer::ViewerReport report = viewer::run_viewer(volume_from(std::move(prepared)), config);
  std::ostringstream line;
  line << std::fixed << std::setprecision(2) << "irvol: viewed " << report.frames << " frames at " << config.width
       << "x" << config.height << ", " << options.updates_per_frame << " updates/frame: frame " << report.mean_frame_ms
       << " ms (simulate " << report.mean_simulate_ms << ", read " << report.mean_read_ms << ", upload "
       << report.mean_upload_ms << ", render " << report.mean_render_ms << ") via " << report.transfer_path << " ("
       << report.transfer_reason << "), OpenGL " << report.gl;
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
  return [options] { return run_view(*options); };
}

}  // namespace irvol::cli
