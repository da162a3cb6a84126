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
  options.simulation.note_ignored();
  if (options.out.empty()) throw UsageError("render: --out image.png is required");
  ensure_parent_writable(options.out);
  if (!options.hdr.empty()) ensure_parent_writable(options.hdr);

  // The GL context first: a machine without OpenGL is refused before any simulation work.
  viewer::HeadlessContext context;
  viewer::Renderer renderer(env::shader_dir());

  PreparedSimulation prepared = prepare_simulation(options.simulation);
  const RunReport report = run_updates(prepared, options.simulation);

  const auto started = std::chrono::steady_clock::now();
  renderer.set_scene(prepared.scene, prepared.grid, prepared.solid);
  renderer.set_lights(prepared.scene.lights);
  viewer::VolumeUpload upload(prepared.simulation->device_info(), env::device_options(), options.render.host_copy);
  const viewer::Camera camera = options.render.camera_for(prepared.scene);
  viewer::RenderSettings settings = options.render.settings;
  if (prepared.directional && options.simulation.sources == SourceModel::Lights &&
      settings.lighting == viewer::LightingMode::DirectAndVolume) {
    std::cerr << "irvol: note: with --sources lights the directional field holds the lights' direct light, which "
                 "--lighting both adds again as shadow-mapped direct light (--lighting volume shows the field "
                 "alone)\n";
  }
  if (prepared.directional) {
    // The field by a host copy (its c0 also as the light texture, for the slice view); no interop path yet.
    renderer.upload_directional(prepared.directional->download_field());
    renderer.upload_light(prepared.directional->download_mean_irradiance());
    settings.directional = true;
    settings.normal_offset_cells = kDirectionalLookupOffset;
  } else {
    prepared.simulation = upload.adopt(std::move(prepared.simulation), prepared.scene.lights);
    upload.upload(*prepared.simulation, renderer);
  }
  if (prepared.simulation->params().visibility) renderer.upload_visibility(prepared.simulation->download_visibility());
  if (options.simulation.sources == SourceModel::Surfaces && !prepared.directional) {
    // The surfaces model's volume is read at the reach points, as its gather and compare read it.
    settings.reach_cells = options.simulation.bounce.reach_cells > 0.0f ? options.simulation.bounce.reach_cells
                                                                        : default_reach_cells(prepared.grid);
  }
  renderer.render(camera, settings, options.render.width, options.render.height);
  const Image image = renderer.read_image();
  const double render_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  // After the image: the timed uploads leave the same light in the texture, but must not count in the render.
  const std::string upload_timings =
      options.time_uploads > 0 && !prepared.directional
          ? viewer::to_string(viewer::time_uploads(upload, *prepared.simulation, renderer, options.time_uploads))
          : std::string();

  write_file_atomic(options.out, png_bytes(image));
  if (!options.hdr.empty()) write_file_atomic(options.hdr, viewer::exr_bytes(renderer.read_hdr()));

  // One line: the simulation's summary, then what was rendered where.
  std::ostringstream line;
  line << summary_line(prepared, options.simulation, report) << "; rendered " << image.width << "x" << image.height
       << " (" << viewer::to_string(settings.lighting) << (settings.shadows ? "" : ", no shadows")
       << (settings.directional      ? ", directional lookup"
           : settings.reach_cells > 0.0f ? ", reach " + fixed_text(settings.reach_cells) + " cells"
           : settings.normal_aware       ? ", normal-aware"
                                         : "")
       << ") in " << std::fixed << std::setprecision(1) << render_seconds * 1e3 << " ms, light by "
       << (settings.directional ? std::string("host copy")
                                : viewer::to_string(upload.choice().path) + " (" + upload.choice().reason + ")")
       << ", " << context.platform()
       << ", " << viewer::gl_description() << ": " << options.out << (options.hdr.empty() ? "" : " and " + options.hdr);
  std::cout << line.str() << std::endl;
  if (!upload_timings.empty()) std::cout << "irvol: " << upload_timings << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_render_command(CLI::App& app) {
  auto options = std::make_shared<RenderCommandOptions>();
  CLI::App* cmd = app.add_subcommand("render", "simulate a scene and render one image headlessly (EGL)");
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
