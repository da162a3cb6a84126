// irvol pathtrace: the path-traced reference image (docs/method.md section 15), from the same camera options as
// render, written as OpenEXR: the whole image, and its direct and indirect parts beside it.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>

#include "commands.hpp"
#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "irvol/pathtrace.hpp"
#include "render_options.hpp"
#include "renderer.hpp"
#include "simulation_options.hpp"
#include "typed_options.hpp"

namespace irvol::cli {

namespace {

struct PathTraceCommandOptions {
  std::string scene = "builtin:cornell";
  std::vector<Light> lights;
  std::optional<double> time;
  std::optional<viewer::EyeAndTarget> camera;
  float fov = 0.0f;
  PathTraceOptions trace;
  std::string out;
  std::string png;
  float exposure = 1.0f;
};

/// `out` with `part` before its extension: out.exr -> out-direct.exr.
std::string part_path(const std::string& out, const std::string& part) {
  const std::filesystem::path path(out);
  return (path.parent_path() / (path.stem().string() + "-" + part + path.extension().string())).string();
}

viewer::HdrImage hdr_of(const std::vector<glm::vec3>& pixels, int width, int height) {
  viewer::HdrImage image;
  image.width = width;
  image.height = height;
  image.rgb.reserve(3 * pixels.size());
  for (const glm::vec3& p : pixels) image.rgb.insert(image.rgb.end(), {p.x, p.y, p.z});
  return image;
}

int run_pathtrace(const PathTraceCommandOptions& o) {
  o.trace.validate();
  if (o.out.empty()) throw UsageError("pathtrace: --out image.exr is required");
  const std::string direct = part_path(o.out, "direct"), indirect = part_path(o.out, "indirect");
  check_output_extension(o.out, "--out", ".exr");
  ensure_parent_writable(o.out);
  if (!o.png.empty()) {
    check_output_extension(o.png, "--png", ".png");
    ensure_parent_writable(o.png);
  }

  const Scene scene = load_scene_with_lights(o.scene, o.lights, o.time);
  const viewer::Camera camera =
      o.camera ? viewer::camera_looking_at(*o.camera, scene, o.fov) : viewer::default_camera(scene, o.fov);
  const float aspect = static_cast<float>(o.trace.width) / static_cast<float>(o.trace.height);
  const auto started = std::chrono::steady_clock::now();
  const PathTraceImage image = path_trace(scene, camera.view_projection(aspect), o.trace);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();

  write_file_atomic(o.out, viewer::exr_bytes(hdr_of(image.total(), image.width, image.height)));
  write_file_atomic(direct, viewer::exr_bytes(hdr_of(image.direct, image.width, image.height)));
  write_file_atomic(indirect, viewer::exr_bytes(hdr_of(image.indirect, image.width, image.height)));
  if (!o.png.empty()) {
    Image picture;
    picture.width = image.width;
    picture.height = image.height;
    for (const glm::vec3& p : image.total()) {
      for (int c = 0; c < 3; ++c) picture.rgb.push_back(srgb_byte(o.exposure * p[c]));
    }
    write_file_atomic(o.png, png_bytes(picture));
  }
  std::cout << "irvol: " << scene.name << ": path-traced " << image.width << "x" << image.height << ", "
            << image.samples << " samples a pixel, at most " << o.trace.max_bounces << " bounces, seed " << o.trace.seed
            << ": relative error of the mean " << std::setprecision(3) << image.relative_error << ", in " << std::fixed
            << std::setprecision(1) << seconds << " s: " << o.out << " (direct " << direct << ", indirect " << indirect
            << (o.png.empty() ? "" : ", picture " + o.png) << ")" << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_pathtrace_command(CLI::App& app) {
  auto options = std::make_shared<PathTraceCommandOptions>();
  CLI::App* cmd =
      app.add_subcommand("pathtrace",
                         "a path-traced reference image of the scene (Lambertian, its lights and emissive surfaces), "
                         "as OpenEXR with its direct and indirect parts");
  cmd->add_option("scene", options->scene, "builtin:cornell, builtin:corridor or a .gltf/.glb file")
      ->capture_default_str();
  add_light_option(*cmd, options->lights);
  add_converted<std::optional<double>>(
      *cmd, "--time", options->time,
      "pose the scene's animations at this time in seconds (each clamped to its own range; default: the rest pose)",
      [](const std::string& text) {
        return std::optional<double>(parse_numbers(text, 1, "--time", "a time in seconds")[0]);
      },
      "SECONDS");
  add_camera_option(*cmd, options->camera,
                    "ex,ey,ez,tx,ty,tz: eye and target (default: the scene's framing, as render)");
  add_float(
      *cmd, "--fov", options->fov, "vertical field of view in degrees (default as render)",
      [](float f) { return f == 0.0f || (f > 0.0f && f < 180.0f); }, "degrees between 0 and 180");
  add_int(*cmd, "--width", options->trace.width, "image width in pixels", 1, 16384, "1 to 16384 pixels")
      ->capture_default_str();
  add_int(*cmd, "--height", options->trace.height, "image height in pixels", 1, 16384, "1 to 16384 pixels")
      ->capture_default_str();
  add_int(*cmd, "--samples", options->trace.samples, "paths per pixel", 1, 1000000, "1 to 1000000")
      ->capture_default_str();
  add_int(*cmd, "--bounces", options->trace.max_bounces, "the most diffuse reflections a path takes", 0, 1000,
          "0 to 1000")
      ->capture_default_str();
  cmd->add_option("--seed", options->trace.seed, "the random sequence (the same seed gives the same image)")
      ->capture_default_str();
  cmd->add_option("--out", options->out,
                  "the image, OpenEXR (required); its direct and indirect parts are written beside it "
                  "(out-direct.exr, out-indirect.exr)");
  cmd->add_option("--png", options->png, "also a picture of it, PNG: times --exposure, clamped to 1, sRGB");
  add_float(
      *cmd, "--exposure", options->exposure, "--png: multiplies the radiance",
      [](float x) { return std::isfinite(x) && x > 0.0f; }, "a positive number")
      ->capture_default_str();
  return [options] { return run_pathtrace(*options); };
}

}  // namespace irvol::cli
