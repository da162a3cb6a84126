// irvol render: simulate, then draw one image headlessly (EGL, no X server) and write it as PNG (and EXR).
#include <chrono>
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

int run_render(const RenderCommandOptions& options) {
  options.simulation.check_combinations();
  if (options.out.empty()) throw UsageError("render: --out image.png is required");
  check_output_extension(options.out, "--out", ".png");
  if (!options.hdr.empty()) check_output_extension(options.hdr, "--hdr", ".exr");
  ensure_parent_writable(options.out);
  if (!options.hdr.empty()) ensure_parent_writable(options.hdr);

  // The GL context first: a machine without OpenGL is refused before any simulation work.
  viewer::HeadlessContext context;
  viewer::Renderer renderer(env::shader_dir());

  Volume volume = prepare_volume(options.simulation);
  const VolumeRun run = run_volume(volume, options.simulation);

  const auto started = std::chrono::steady_clock::now();
  renderer.set_scene(volume.scene(), volume.grid(), volume.solid());
  renderer.set_lights(volume.scene().lights);
  viewer::VolumeUpload upload(volume.device_info(), env::device_options(), options.render.host_copy);
  const viewer::Camera camera = options.render.camera_for(volume.scene());
  viewer::RenderSettings settings = options.render.settings;
  if (volume.engine() == Engine::Gather && volume.setup().sources == SourceModel::Lights &&
      settings.lighting == viewer::LightingMode::DirectAndVolume) {
    std::cerr << "irvol: note: with --sources lights the gather volume's field holds the lights' direct light, "
                 "which --lighting both adds again as shadow-mapped direct light (--lighting volume shows the field "
                 "alone)\n";
  }
  viewer::adopt_volume(volume, upload);
  viewer::upload_volume(volume, upload, renderer, true, true);
  viewer::set_lookup(volume, settings);
  renderer.render(camera, settings, options.render.width, options.render.height);
  const Image image = renderer.read_image();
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
       << (options.hdr.empty() ? "" : " and " + options.hdr);
  std::cout << line.str() << std::endl;
  if (!upload_timings.empty()) std::cout << "irvol: " << upload_timings << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_render_command(CLI::App& app) {
  auto options = std::make_shared<RenderCommandOptions>();
  CLI::App* cmd = app.add_subcommand("render", "simulate a scene and render one image headlessly (EGL): the gather volume, or --volume diffusion");
  options->simulation.add_to(*cmd);
  options->render.add_to(*cmd);
  cmd->add_option("--out", options->out, "the rendered image, PNG (required)");
  cmd->add_option("--hdr", options->hdr, "also write the linear radiance as OpenEXR");
  add_int(*cmd, "--time-uploads", options->time_uploads,
          "after the render, time N uploads of the light by the host copy and by CL/GL interop where it runs", 0,
          100000, "0 to 100000");
  return [options] { return run_render(*options); };
}

}  // namespace irvol::cli
