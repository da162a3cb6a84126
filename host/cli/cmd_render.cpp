// irvol render: simulate, then draw one image headlessly (EGL, no X server) and write it as PNG (and EXR).
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "commands.hpp"
#include "environment.hpp"
#include "headless_context.hpp"
#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "render_options.hpp"
#include "renderer.hpp"
#include "simulation_options.hpp"
#include "typed_options.hpp"
#include "volume_upload.hpp"

namespace irvol::cli {

namespace {

struct RenderCommandOptions {
  SimulationOptions simulation;
  PlaybackOptions playback;
  const CLI::App* command = nullptr;
  RenderOptions render;
  std::string out;
  std::string hdr;
  int time_uploads = 0;
};

std::string fixed_text(float x) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << x;
  return s.str();
}

/// Frame k's image with --frames: beside --out, its stem, a dash and the frame number in at least four digits
/// (out.png: out-0000.png, out-0001.png, ...).
std::string frame_image_path(const std::string& out, int frame, int frames) {
  const std::filesystem::path path(out);
  const int digits = std::max(4, static_cast<int>(std::to_string(std::max(frames - 1, 0)).size()));
  std::ostringstream name;
  name << path.stem().string() << "-" << std::setw(digits) << std::setfill('0') << frame << path.extension().string();
  return (path.parent_path() / name.str()).string();
}

int run_render(const RenderCommandOptions& options) {
  options.simulation.check_combinations();
  options.playback.check(options.simulation, *options.command);
  if (options.out.empty()) throw UsageError("render: --out image.png is required");
  check_output_extension(options.out, "--out", ".png");
  if (!options.hdr.empty()) check_output_extension(options.hdr, "--hdr", ".exr");
  ensure_parent_writable(options.out);
  if (!options.hdr.empty()) ensure_parent_writable(options.hdr);

  // The GL context first: a machine without OpenGL is refused before any simulation work.
  viewer::HeadlessContext context;
  viewer::Renderer renderer(env::shader_dir());

  SimulationOptions posed = options.simulation;
  if (options.playback.frames > 0) posed.time = options.playback.time_of(options.simulation, 0);
  Volume volume = prepare_volume(posed);
  viewer::VolumeUpload upload(volume.device_info(), env::device_options(), options.render.host_copy);
  // One camera for every frame: the first pose's (a camera that followed the moving geometry would hide the motion).
  const viewer::Camera camera = options.render.camera_for(volume.scene());
  viewer::RenderSettings settings = options.render.settings;
  // The volume as it is now, drawn.
  const auto draw = [&] {
    renderer.set_scene(volume.scene(), volume.grid(), volume.solid());
    renderer.set_lights(volume.scene().lights);
    viewer::adopt_volume(volume, upload);
    viewer::upload_volume(volume, upload, renderer, true, true);
    viewer::set_lookup(volume, settings);
    renderer.render(camera, settings, options.render.width, options.render.height);
    return renderer.read_image();
  };
  const int frames = options.playback.frames;
  play_frames(volume, posed, options.playback, [&](const PlayedFrame& frame) {
    write_file_atomic(frame_image_path(options.out, frame.frame, frames), png_bytes(draw()));
  });
  const VolumeRun run = run_volume(volume, options.simulation);

  const auto started = std::chrono::steady_clock::now();
  if (volume.engine() == Engine::Gather && volume.setup().sources == SourceModel::Lights &&
      settings.lighting == viewer::LightingMode::DirectAndVolume) {
    std::cerr << "irvol: note: with --sources lights the gather volume's field holds the lights' direct light, "
                 "which --lighting both adds again as shadow-mapped direct light (--lighting volume shows the field "
                 "alone)\n";
  }
  const Image image = draw();
  const double render_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  // After the image: the timed uploads leave the same light in the texture, but must not count in the render.
  const std::string upload_timings =
      options.time_uploads > 0 && volume.engine() == Engine::Diffusion
          ? viewer::to_string(viewer::time_uploads(upload, *volume.diffusion(), renderer, options.time_uploads))
          : std::string();

  write_file_atomic(options.out, png_bytes(image));
  if (!options.hdr.empty()) write_file_atomic(options.hdr, viewer::exr_bytes(renderer.read_hdr()));

  // One line: the simulation's summary, then what was rendered where.
  std::ostringstream line;
  line << volume.summary(run) << "; rendered " << image.width << "x" << image.height << " ("
       << viewer::to_string(settings.lighting) << (settings.shadows ? "" : ", no shadows")
       << (settings.gather               ? ", directional lookup"
           : settings.reach_cells > 0.0f ? ", reach " + fixed_text(settings.reach_cells) + " cells"
           : settings.normal_aware       ? ", normal-aware"
                                         : "")
       << ") in " << std::fixed << std::setprecision(1) << render_seconds * 1e3 << " ms, light by "
       << (settings.gather ? std::string("host copy")
                           : viewer::to_string(upload.choice().path) + " (" + upload.choice().reason + ")")
       << ", " << context.platform() << ", " << viewer::gl_description() << ": " << options.out
       << (options.hdr.empty() ? "" : " and " + options.hdr)
       << (frames > 0 ? " after " + std::to_string(frames) + " frames played: " +
                            frame_image_path(options.out, 0, frames) + " to " +
                            frame_image_path(options.out, frames - 1, frames)
                      : std::string());
  std::cout << line.str() << std::endl;
  if (!upload_timings.empty()) std::cout << "irvol: " << upload_timings << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_render_command(CLI::App& app) {
  auto options = std::make_shared<RenderCommandOptions>();
  CLI::App* cmd = app.add_subcommand("render", "simulate a scene and render one image headlessly (EGL): the gather volume, or --volume diffusion");
  options->simulation.add_to(*cmd);
  options->playback.add_to(*cmd);
  options->command = cmd;
  options->render.add_to(*cmd);
  cmd->add_option("--out", options->out,
                  "the rendered image, PNG (required); with --frames also each frame's, numbered beside it "
                  "(out-0000.png, ...)");
  cmd->add_option("--hdr", options->hdr, "also write the linear radiance as OpenEXR");
  add_int(*cmd, "--time-uploads", options->time_uploads,
          "after the render, time N uploads of the light by the host copy and by CL/GL interop where it runs", 0,
          100000, "0 to 100000");
  return [options] { return run_render(*options); };
}

}  // namespace irvol::cli
