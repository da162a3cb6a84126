// The one renderer behind `irvol render` and `irvol view`: the scene's meshes, their emission, lit by the volume's
// light (indirect) and by shadow-mapped lights (direct: point, spot, directional, and the emissive surfaces as
// emitter proxies), tone-mapped to sRGB, with debug views.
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

/// Which light reaches the surfaces: the volume's (indirect) light, the lights' direct light, or both. Emissive
/// surfaces show their emission in every mode.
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
  /// > 0: the surfaces model's lookup (irvol::reach_points with this reach, in cells), instead of the above.
  float reach_cells = 0.0f;
  /// The volume term is the gather field's lookup (irvol::reference_gather_lookup, offset
  /// normal_offset_cells) instead of the light texture's; the field comes from upload_gather_field().
  bool gather = false;
  ToneMap tone_map = ToneMap::Filmic;
  /// Multiplies the radiance before the tone map: 1.5 pi shows a surface of irradiance E and albedo rho as 1.5 rho E.
  float exposure = 4.712389f;
  float ambient = 0.02f;  ///< irradiance added everywhere (times the base colour)
  /// Cube-face side of point, spot and emitter lights' shadow maps; directional lights' maps are twice as wide.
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

  /// Uploads the meshes, the solid mask and an empty light volume for `grid`; the scene's emissive surfaces
  /// become emitter proxies (emitter_proxies()) beside the lights of set_lights().
  void set_scene(const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid);
  /// The punctual lights of the direct term and the markers (the scene's, or --light's). With the emitter
  /// proxies, the direct term draws kMaxDirectLights of them at most: where there are more, the brightest
  /// (luminance of the colour, positional lights' intensity over the scene's radius squared), with one warning
  /// on stderr per renderer.
  void set_lights(const std::vector<Light>& lights);
  /// The lights the direct term draws: those of set_lights() and the emitter proxies, at most kMaxDirectLights.
  const std::vector<Light>& direct_lights() const;
  /// The host-copy path: three floats per cell (Simulation::download_light()) into the RGBA16F volume texture.
  void upload_light(const std::vector<float>& rgb);
  /// The interop path: the light from `pixel_buffer`, an OpenGL buffer of RGBA texels of `type` (GL_HALF_FLOAT or
  /// GL_FLOAT) per cell, x fastest (Simulation::copy_light_to), into the volume texture on the device.
  /// `peak_luminance` scales the light slice, as upload_light() scales it by the light it is given.
  void upload_light_from_buffer(GLuint pixel_buffer, GLenum type, float peak_luminance);
  /// The gather field, irvol::kGatherCoefficients floats per cell (GatherVolume::download_field()),
  /// into three RGBA16F volume textures (one per channel).
  void upload_gather_field(const std::vector<float>& field);
  /// The same from GatherVolume::download_planes() (3 planes of 4 floats per cell), with no repacking.
  void upload_gather_planes(const std::vector<float>& planes);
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

/// The emissive surfaces of `scene` as a few emitter lights for the direct term: its emissive triangles grouped by
/// material and plane, each group one emitter per emitting side, or 2 x 2 (by area, empty quarters dropped) where
/// the group is wider than a tenth of the scene's diagonal; each at the centroid of its part, moved 0.002 of the
/// diagonal off the surface along its normal so that the surface's own shadow map does not hide it, with
/// intensity emission x its part's area along the normal. Their intensities add up to emission x area per side.
std::vector<Light> emitter_proxies(const Scene& scene);

/// OpenEXR bytes (half-float RGB, zip compression) of an HDR image, via tinyexr; throws IoError on failure.
std::string exr_bytes(const HdrImage& image);

}  // namespace irvol::viewer
