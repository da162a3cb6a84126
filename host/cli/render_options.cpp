#include "render_options.hpp"

#include <cmath>

#include "irvol/error.hpp"

namespace irvol::cli {

namespace {
constexpr int kMaxImageSide = 16384;

struct SliceChoice {
  int axis = -1;
  int cell = -1;
};

SliceChoice parse_slice(const std::string& text) {
  SliceChoice choice;
  if (text.empty()) return choice;
  const std::string axis = text.substr(0, text.find(','));
  if (axis == "x") choice.axis = 0;
  else if (axis == "y") choice.axis = 1;
  else if (axis == "z") choice.axis = 2;
  else throw UsageError("--slice '" + text + "': expected x, y or z, optionally followed by ,CELL");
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
}  // namespace

void RenderOptions::add_to(CLI::App& app) {
  app.add_option("--camera", camera, "ex,ey,ez,tx,ty,tz: eye and target (default: the scene's framing)");
  app.add_option("--fov", fov, "vertical field of view in degrees (default 39.3077 for the Cornell box, else 45)");
  app.add_option("--width", width, "image width in pixels")->capture_default_str();
  app.add_option("--height", height, "image height in pixels")->capture_default_str();
  app.add_option("--lighting", lighting, "volume (indirect only), direct (shadow-mapped only) or both")
      ->capture_default_str();
  app.add_flag("--no-shadows", no_shadows, "direct light without shadow maps");
  app.add_flag("--normal-aware", normal_aware, "normal-aware lookup (METHOD.md section 6)");
  app.add_option("--normal-offset", normal_offset, "normal-aware lookup: offset along the normal, in cells")
      ->capture_default_str();
  app.add_option("--tone-map", tone_map, "filmic, reinhard or clamp")->capture_default_str();
  app.add_option("--exposure", exposure, "multiplies the radiance before tone mapping")->capture_default_str();
  app.add_option("--ambient", ambient, "irradiance added everywhere, times the base colour")->capture_default_str();
  app.add_option("--falloff", falloff,
                 "direct light is full within this fraction of the scene's diagonal, inverse-square beyond")
      ->capture_default_str();
  app.add_flag("--show-solid", show_solid, "debug view: solid cells as cubes instead of the meshes");
  app.add_flag("--show-lights", show_lights, "debug view: a small cube at each light");
  app.add_option("--slice", slice, "debug view: x|y|z[,CELL], an axis-aligned slice of cells in false colour");
  app.add_option("--slice-content", slice_content, "what the slice shows: light, solid or visibility (with --visibility)")->capture_default_str();
}

void RenderOptions::validate() const {
  if (width < 1 || width > kMaxImageSide || height < 1 || height > kMaxImageSide) {
    throw UsageError("--width/--height " + std::to_string(width) + "x" + std::to_string(height) +
                     ": expected 1 to 16384 pixels each");
  }
  if (!(fov == 0.0f || (fov > 0.0f && fov < 180.0f))) {
    throw UsageError("--fov " + std::to_string(fov) + ": expected degrees between 0 and 180");
  }
  if (!std::isfinite(exposure) || exposure <= 0.0f) throw UsageError("--exposure: expected a positive number");
  if (!std::isfinite(ambient) || ambient < 0.0f) throw UsageError("--ambient: expected 0 or more");
  if (!std::isfinite(falloff) || falloff <= 0.0f) throw UsageError("--falloff: expected a positive fraction");
  if (!std::isfinite(normal_offset) || normal_offset < 0.0f || normal_offset > 4.0f) {
    throw UsageError("--normal-offset: expected 0 to 4 cells");
  }
  if (slice_content != "light" && slice_content != "solid" && slice_content != "visibility") {
    throw UsageError("--slice-content '" + slice_content + "': expected light, solid or visibility");
  }
  parse_slice(slice);
  settings();
  // The camera's numbers are checked before any simulation work (the scene only sets the clip planes).
  if (!camera.empty()) viewer::camera_from_text(camera, Scene{}, fov);
}

viewer::RenderSettings RenderOptions::settings() const {
  viewer::RenderSettings s;
  s.lighting = viewer::parse_lighting_mode(lighting);
  s.shadows = !no_shadows;
  s.normal_aware = normal_aware;
  s.normal_offset_cells = normal_offset;
  s.tone_map = viewer::parse_tone_map(tone_map);
  s.exposure = exposure;
  s.ambient = ambient;
  s.falloff_fraction = falloff;
  s.show_solid_cells = show_solid;
  s.show_lights = show_lights;
  const SliceChoice choice = parse_slice(slice);
  s.show_slice = choice.axis >= 0;
  s.slice_axis = choice.axis >= 0 ? choice.axis : 2;
  s.slice_cell = choice.cell;
  s.slice_content = slice_content == "solid"        ? viewer::SliceContent::Solid
                    : slice_content == "visibility" ? viewer::SliceContent::Visibility
                                                    : viewer::SliceContent::Light;
  return s;
}

viewer::Camera RenderOptions::camera_for(const Scene& scene) const {
  return camera.empty() ? viewer::default_camera(scene, fov) : viewer::camera_from_text(camera, scene, fov);
}

}  // namespace irvol::cli
