#include "render_options.hpp"

#include <cmath>
#include <sstream>
#include <vector>

#include "irvol/error.hpp"
#include "typed_options.hpp"

namespace irvol::cli {

namespace {

constexpr int kMaxImageSide = 16384;

/// --slice "x|y|z[,CELL]": the slice's normal axis (0 x, 1 y, 2 z) and cell layer (-1: the middle one).
struct SliceChoice {
  int axis = 2;
  int cell = -1;
};

SliceChoice parse_slice(const std::string& text) {
  SliceChoice choice;
  const std::string axis = text.substr(0, text.find(','));
  if (axis == "x")
    choice.axis = 0;
  else if (axis == "y")
    choice.axis = 1;
  else if (axis == "z")
    choice.axis = 2;
  else
    throw UsageError("--slice '" + text + "': expected x, y or z, optionally followed by ,CELL");
  if (text.find(',') != std::string::npos) {
    const std::string cell = text.substr(text.find(',') + 1);
    std::size_t used = 0;
    int value = -1;
    try {
      value = std::stoi(cell, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (cell.empty() || used != cell.size() || value < 0) {
      throw UsageError("--slice '" + text + "': the cell index must be a whole number, 0 or more");
    }
    choice.cell = value;
  }
  return choice;
}

bool positive(float x) { return std::isfinite(x) && x > 0.0f; }

}  // namespace

CLI::Option* add_camera_option(CLI::App& app, std::optional<viewer::EyeAndTarget>& camera, const std::string& help) {
  return add_parsed(
      app, "--camera", help,
      [&camera](const std::string& text) {
        const std::vector<double> v =
            parse_numbers(text, 6, "--camera", "six numbers ex,ey,ez,tx,ty,tz (eye and target)");
        for (double x : v) {
          if (std::fabs(x) > 3.0e38) throw UsageError("--camera '" + text + "': value out of float range");
        }
        viewer::EyeAndTarget placement;
        placement.eye = glm::vec3(glm::dvec3(v[0], v[1], v[2]));
        placement.target = glm::vec3(glm::dvec3(v[3], v[4], v[5]));
        if (placement.eye == placement.target) {
          throw UsageError("--camera '" + text + "': eye and target are the same point");
        }
        camera = placement;
      },
      "EX,EY,EZ,TX,TY,TZ");
}

void RenderOptions::add_to(CLI::App& app) {
  viewer::RenderSettings& s = settings;
  add_camera_option(app, camera, "ex,ey,ez,tx,ty,tz: eye and target (default: the scene's framing)");
  add_float(
      app, "--fov", fov, "vertical field of view in degrees (default 39.3077 for the Cornell box, else 45)",
      [](float f) { return f == 0.0f || (f > 0.0f && f < 180.0f); }, "degrees between 0 and 180");
  add_int(app, "--width", width, "image width in pixels", 1, kMaxImageSide, "1 to 16384 pixels")->capture_default_str();
  add_int(app, "--height", height, "image height in pixels", 1, kMaxImageSide, "1 to 16384 pixels")
      ->capture_default_str();
  add_enum(
      app, "--lighting", s.lighting, "volume (indirect only), direct (shadow-mapped only) or both",
      names_of({viewer::LightingMode::Volume, viewer::LightingMode::Direct, viewer::LightingMode::DirectAndVolume}),
      "lighting");
  app.add_flag_callback(
      "--no-shadows", [&s] { s.shadows = false; }, "direct light without shadow maps");
  app.add_flag("--normal-aware", s.normal_aware, "normal-aware lookup (docs/method.md section 6)");
  add_float(
      app, "--normal-offset", s.normal_offset_cells, "normal-aware lookup: offset along the normal, in cells",
      [](float x) { return x >= 0.0f && x <= 4.0f; }, "0 to 4 cells")
      ->capture_default_str();
  add_enum(app, "--tone-map", s.tone_map, "filmic, reinhard or clamp",
           names_of({viewer::ToneMap::Filmic, viewer::ToneMap::Reinhard, viewer::ToneMap::Clamp}), "tone map");
  add_float(app, "--exposure", s.exposure,
            "multiplies the radiance before tone mapping (1.5 pi: a surface of albedo rho and irradiance E shows as "
            "1.5 rho E)",
            positive, "a positive number")
      ->capture_default_str();
  add_float(
      app, "--ambient", s.ambient, "irradiance added everywhere, times the base colour",
      [](float x) { return std::isfinite(x) && x >= 0.0f; }, "0 or more")
      ->capture_default_str();
  app.add_flag("--host-copy", host_copy,
               "the light reaches OpenGL by the host copy even where CL/GL interop (cl_khr_gl_sharing) could run");
  app.add_flag("--show-solid", s.show_solid_cells, "debug view: solid cells as cubes instead of the meshes");
  app.add_flag("--show-lights", s.show_lights, "debug view: a small cube at each light");
  add_parsed(
      app, "--slice", "debug view: x|y|z[,CELL], an axis-aligned slice of cells in false colour",
      [&s](const std::string& text) {
        if (text.empty()) return;  // no slice, as without the option
        const SliceChoice choice = parse_slice(text);
        s.show_slice = true;
        s.slice_axis = choice.axis;
        s.slice_cell = choice.cell;
      },
      "X|Y|Z[,CELL]");
  add_enum(app, "--slice-content", s.slice_content,
           "what the slice shows: light, solid or visibility (with --visibility)",
           {{"light", viewer::SliceContent::Light},
            {"solid", viewer::SliceContent::Solid},
            {"visibility", viewer::SliceContent::Visibility}},
           "slice content");
}

viewer::Camera RenderOptions::camera_for(const Scene& scene) const {
  return camera ? viewer::camera_looking_at(*camera, scene, fov) : viewer::default_camera(scene, fov);
}

}  // namespace irvol::cli
