// The options `irvol render` and `irvol view` share: camera, image size, lighting, tone map, debug views.
#pragma once
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "camera.hpp"
#include "renderer.hpp"

namespace irvol::cli {

/// Camera and render settings, each typed and checked when parsed.
struct RenderOptions {
  /// --camera ex,ey,ez,tx,ty,tz; none: the scene's default framing.
  std::optional<viewer::EyeAndTarget> camera;
  float fov = 0.0f;  ///< vertical, degrees, in (0, 180); 0: the default (the Cornell box's published 39.3077)
  int width = 512;   ///< 1 to 16384 pixels
  int height = 512;
  /// --lighting, --no-shadows, --normal-aware, --normal-offset, --tone-map, --exposure, --ambient,
  /// --show-solid, --show-lights, --slice and --slice-content.
  viewer::RenderSettings settings;
  /// --host-copy: the light reaches the texture by the host copy even where CL/GL interop could run.
  bool host_copy = false;

  /// Registers the options on a subcommand.
  void add_to(CLI::App& app);
  /// The camera: --camera and --fov, else the scene's default framing.
  viewer::Camera camera_for(const Scene& scene) const;
};

/// Adds --camera ("ex,ey,ez,tx,ty,tz", checked when parsed) into `camera`.
CLI::Option* add_camera_option(CLI::App& app, std::optional<viewer::EyeAndTarget>& camera, const std::string& help);

}  // namespace irvol::cli
