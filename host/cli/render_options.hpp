// The options `irvol render` and `irvol view` share: camera, image size, lighting, tone map, debug views.
#pragma once
#include <string>

#include <CLI/CLI.hpp>

#include "camera.hpp"
#include "renderer.hpp"

namespace irvol::cli {

/// Camera and render settings as given on the command line.
struct RenderOptions {
  std::string camera;       ///< "ex,ey,ez,tx,ty,tz"; empty: the scene's default framing
  float fov = 0.0f;         ///< vertical, degrees; 0: the default (the Cornell box's published 39.3077)
  int width = 512;
  int height = 512;
  std::string lighting = "both";
  bool no_shadows = false;
  bool normal_aware = false;
  float normal_offset = 0.5f;
  std::string tone_map = "filmic";
  float exposure = viewer::RenderSettings{}.exposure;
  float ambient = viewer::RenderSettings{}.ambient;
  float falloff = viewer::RenderSettings{}.falloff_fraction;
  bool show_solid = false;
  bool show_lights = false;
  std::string slice;        ///< "x|y|z[,CELL]"
  std::string slice_content = "light";

  /// Registers the options on a subcommand.
  void add_to(CLI::App& app);
  /// Throws UsageError naming a bad value.
  void validate() const;
  /// The renderer's settings.
  viewer::RenderSettings settings() const;
  /// The camera: --camera and --fov, else the scene's default framing.
  viewer::Camera camera_for(const Scene& scene) const;
};

}  // namespace irvol::cli
