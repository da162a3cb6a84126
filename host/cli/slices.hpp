// A quick look at a simulated volume without OpenGL: false-colour slices through the light grid.
#pragma once
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/grid.hpp"
#include "irvol/io.hpp"
#include "irvol/volume.hpp"

namespace irvol::cli {

/// Three axis-aligned slices through `focus` (front XY, top XZ, side ZY), each in two rows: the light
/// tone-mapped as RGB (top) and log10 luminance over four decades in false colour (middle), and, when
/// `visibility` is given, the cell visibility V in grey (bottom: black 0, white 1). Solid cells are blended
/// with grey in the light rows, and drawn dark blue in the visibility row, so the geometry shows.
Image light_slices_image(const GridSpec& grid, const std::vector<float>& rgb, const std::vector<std::uint8_t>& solid,
                         const glm::ivec3& focus, const std::vector<float>& visibility = {});


/// The slices of a volume's mean irradiance (with the diffusion's visibility where it has it) through its first
/// light in an open cell (the diffusion: the first injected light's cell), else the grid's centre.
Image light_slices_image(const Volume& volume);

}  // namespace irvol::cli
