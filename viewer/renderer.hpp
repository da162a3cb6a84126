// The one renderer behind `irvol render` and `irvol view`: the scene's meshes lit by the volume's light
// (indirect) and by shadow-mapped point lights (direct), tone-mapped to sRGB, with debug views.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "camera.hpp"
#include "gl.hpp"
#include "irvol/grid.hpp"
#include "irvol/io.hpp"
#include "irvol/scene.hpp"

namespace irvol::viewer {

/// Which light reaches the surfaces: the volume's (indirect) light, the point lights' direct light, or both.
enum class LightingMode { Volume, Direct, DirectAndVolume };
enum class ToneMap { Filmic, Reinhard, Clamp };
/// What the debug slice shows.
enum class SliceContent { Light, Solid, Visibility };

/// "volume", "direct", "both".
std::string to_string(LightingMode mode);
/// "filmic", "reinhard", "clamp".
std::string to_string(ToneMap tone_map);

/// Everything that changes how a frame looks; all of it can change between frames.
struct RenderSettings {
  LightingMode lighting = LightingMode::DirectAndVolume;
  bool shadows = true;
  bool normal_aware = false;  ///< docs/method.md section 6's normal-aware lookup (kernels/lookup.cl)
  float normal_offset_cells = 0.5f;
  ToneMap tone_map = ToneMap::Filmic;
  float exposure = 1.5f;
  float ambient = 0.02f;  ///< irradiance added everywhere (times the base colour)
  /// Direct light is the light's colour times the cosine within this fraction of the scene's diagonal, and
  /// falls off with the inverse square beyond it.
  float falloff_fraction = 0.1f;
  int shadow_map_size = 512;
  bool show_solid_cells = false;  ///< draw solid cells as cubes instead of the meshes
  bool show_lights = false;       ///< a small cube at each light, in its colour
  bool show_slice = false;
  int slice_axis = 2;   ///< the slice's normal: 0 x, 1 y, 2 z
  int slice_cell = -1;  ///< which layer of cells; -1: the middle one
  SliceContent slice_content = SliceContent::Light;
};

/// A linear-light float RGB image (row 0 at the top).
struct HdrImage {
  int width = 0;
  int height = 0;
  std::vector<float> rgb;
};

/// Needs a current OpenGL 3.3+ core context for its whole life. Draws into its own framebuffers: a
/// half-float HDR target and an 8-bit sRGB-encoded result, read back by read_image() or blitted to a window.
class Renderer {
 public:
  /// `shader_dir`: read the GLSL sources from this folder instead of the copies embedded at build time.
  explicit Renderer(const std::string& shader_dir = {});
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  /// Uploads the meshes, the solid mask and an empty light volume for `grid`.
  void set_scene(const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid);
  /// The point lights of the direct term and the markers; the first 8 are drawn with direct light.
  void set_lights(const std::vector<PointLight>& lights);
  /// The host-copy path: three floats per cell (Simulation::download_light()) into the RGBA16F volume texture.
  void upload_light(const std::vector<float>& rgb);
  /// The interop path: the light from `pixel_buffer`, an OpenGL buffer of RGBA texels of `type` (GL_HALF_FLOAT or
  /// GL_FLOAT) per cell, x fastest (Simulation::copy_light_to), into the volume texture on the device.
  /// `peak_luminance` scales the light slice, as upload_light() scales it by the light it is given.
  void upload_light_from_buffer(GLuint pixel_buffer, GLenum type, float peak_luminance);
  /// V per cell of the visibility extension (Simulation::download_visibility()), for the visibility slice.
  void upload_visibility(const std::vector<float>& visibility);
  /// The RGBA16F 3D texture holding the light (for tests and for an interop path that writes it directly).
  GLuint light_texture() const;
  const GridSpec& grid() const;

  /// Renders one frame of `width` x `height` pixels.
  void render(const Camera& camera, const RenderSettings& settings, int width, int height);
  /// The framebuffer holding the last frame's display colours (8-bit, sRGB-encoded).
  GLuint result_framebuffer() const;
  int width() const;
  int height() const;
  /// The last frame as displayed.
  Image read_image() const;
  /// The last frame's linear radiance, before exposure and tone map.
  HdrImage read_hdr() const;

  /// Which lights the direct term uses at most.
  static constexpr int kMaxDirectLights = 8;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

/// OpenEXR bytes (half-float RGB, zip compression) of an HDR image, via tinyexr; throws IoError on failure.
std::string exr_bytes(const HdrImage& image);

}  // namespace irvol::viewer
