#include "slices.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace irvol::cli {

namespace {

float luminance(const float* rgb) { return 0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2]; }

std::uint8_t to_byte(float linear) {
  const float c = std::clamp(linear, 0.0f, 1.0f);
  const float srgb = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
  return static_cast<std::uint8_t>(std::lround(srgb * 255.0f));
}

/// A black-purple-red-yellow-white ramp, t in [0, 1]; linear RGB.
glm::vec3 false_colour(float t) {
  static const std::array<glm::vec3, 5> stops = {
      {{0.0f, 0.0f, 0.0f}, {0.25f, 0.0f, 0.45f}, {0.85f, 0.1f, 0.1f}, {1.0f, 0.75f, 0.0f}, {1.0f, 1.0f, 1.0f}}};
  t = std::clamp(t, 0.0f, 1.0f) * static_cast<float>(stops.size() - 1);
  const auto lower = std::min(static_cast<std::size_t>(t), stops.size() - 2);
  const float f = t - static_cast<float>(lower);
  return stops[lower] * (1.0f - f) + stops[lower + 1] * f;
}

struct Panel {
  int axis_u, axis_v;  // grid axes along the panel's x (right) and y (up)
  int fixed_axis;
};

}  // namespace

Image light_slices_image(const GridSpec& grid, const std::vector<float>& rgb, const std::vector<std::uint8_t>& solid,
                         const glm::ivec3& focus, const std::vector<float>& visibility) {
  const int rows = visibility.empty() ? 2 : 3;
  const glm::ivec3 d = grid.dims;
  const int largest = std::max({d.x, d.y, d.z});
  const int scale = std::max(1, 256 / largest);
  const int margin = 8;
  // Front view (x right, y up), top view (x right, z up), side view (z right, y up).
  const std::array<Panel, 3> panels = {{{0, 1, 2}, {0, 2, 1}, {2, 1, 0}}};

  // Exposure from the bright end of the lit cells, ignoring the few light cells themselves.
  std::vector<float> lum;
  for (std::size_t c = 0; c < solid.size(); ++c) {
    const float l = luminance(&rgb[c * 3]);
    if (l > 0.0f && std::isfinite(l)) lum.push_back(l);
  }
  float bright = 1.0f;
  if (!lum.empty()) {
    const auto at = lum.begin() + static_cast<std::ptrdiff_t>(static_cast<double>(lum.size() - 1) * 0.99);
    std::nth_element(lum.begin(), at, lum.end());
    bright = std::max(*at, 1e-30f);
  }
  const float exposure = 1.5f / bright;
  const float log_top = std::log10(bright) + 0.5f;

  int width = margin;
  for (const Panel& p : panels) width += d[p.axis_u] * scale + margin;
  int panel_height = 0;
  for (const Panel& p : panels) panel_height = std::max(panel_height, d[p.axis_v] * scale);
  const int height = rows * panel_height + (rows + 1) * margin;

  Image image;
  image.width = width;
  image.height = height;
  image.rgb.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3, 24);

  int x0 = margin;
  for (const Panel& p : panels) {
    const int nu = d[p.axis_u];
    const int nv = d[p.axis_v];
    for (int row = 0; row < rows; ++row) {
      const int y0 = margin + row * (panel_height + margin);
      for (int v = 0; v < nv; ++v) {
        for (int u = 0; u < nu; ++u) {
          glm::ivec3 cell = focus;
          cell[p.axis_u] = u;
          cell[p.axis_v] = v;
          const std::size_t ci = grid.index(cell.x, cell.y, cell.z);
          const float* value = &rgb[ci * 3];
          glm::vec3 colour;
          if (row == 0) {
            for (int ch = 0; ch < 3; ++ch) {
              const float x = value[ch] * exposure;
              colour[ch] = x / (1.0f + x);  // Reinhard
            }
          } else if (row == 1) {
            const float l = luminance(value);
            colour = l > 0.0f ? false_colour((std::log10(l) - (log_top - 4.0f)) / 4.0f) : glm::vec3(0.0f);
          } else {
            colour = glm::vec3(std::clamp(visibility[ci], 0.0f, 1.0f));
          }
          if (solid[ci]) colour = row == 2 ? glm::vec3(0.05f, 0.1f, 0.35f) : colour * 0.6f + glm::vec3(0.25f);
          for (int sy = 0; sy < scale; ++sy) {
            for (int sx = 0; sx < scale; ++sx) {
              const int px = x0 + u * scale + sx;
              const int py = y0 + (nv - 1 - v) * scale + sy;  // v grows upwards
              std::uint8_t* out = &image.rgb[(static_cast<std::size_t>(py) * static_cast<std::size_t>(width) +
                                              static_cast<std::size_t>(px)) *
                                             3];
              for (int ch = 0; ch < 3; ++ch) out[ch] = to_byte(colour[ch]);
            }
          }
        }
      }
    }
    x0 += nu * scale + margin;
  }
  return image;
}

Image light_slices_image(const Volume& volume) {
  const GridSpec& grid = volume.grid();
  glm::ivec3 focus = grid.dims / 2;
  const Simulation* diffusion = volume.engine() == Engine::Diffusion ? volume.diffusion() : nullptr;
  if (diffusion) {
    for (const LightPlacement& p : diffusion->light_placements()) {
      if (p.injected) {
        focus = p.cell;
        break;
      }
    }
  } else {
    for (const Light& light : volume.lights()) {
      const glm::ivec3 c = glm::ivec3(glm::floor(grid.world_to_grid(light.position)));
      // Emitter pieces lie on their surface, in solid cells: the slices go through a light in the open, if any.
      if (grid.inside(c.x, c.y, c.z) && light.type != LightType::Directional &&
          volume.solid()[grid.index(c.x, c.y, c.z)] == 0) {
        focus = c;
        break;
      }
    }
  }
  const std::vector<float> visibility =
      diffusion && diffusion->params().visibility ? diffusion->download_visibility() : std::vector<float>{};
  return light_slices_image(grid, volume.mean_irradiance(), volume.solid(), focus, visibility);
}

}  // namespace irvol::cli
