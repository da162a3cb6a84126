// What the direct light's C++ reference (host/src/reference/direct_light_reference.cpp) and its device version
// (direct_light.cpp, kernels/direct.cl) share: where rays start and end, and how the lights are split into chunks.
// Both sides take these floats from here, so that they march the same rays.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/device.hpp"
#include "irvol/grid.hpp"
#include "irvol/scene.hpp"
#include "irvol/surfaces.hpp"

namespace irvol::direct {

/// What a cell is to the march (occluder_map): open, solid without a surface cell (inside closed geometry, or no
/// open face neighbour: always blocks), or else the index of the surface cell it is (blocks where the ray crosses
/// that cell's plane).
constexpr std::int32_t kOpenCell = -1;
constexpr std::int32_t kSolidCell = -2;

/// A ray passes a surface cell only when both ends of its piece inside the cell lie more than this many cells
/// in front of, or both behind, the cell's plane. Where the ray crosses a surface at a face shared by two of
/// its cells, each cell evaluates that point against its own plane; float rounding (about ulp(grid size) per
/// coordinate: under 3e-4 cells in grids up to 1024 a side) must not let both cells call it clear, or light
/// would leak through. The margin fattens surfaces by a negligible 1e-3 cells.
constexpr float kPlaneMargin = 1e-3f;

/// The march's view of the grid: kOpenCell or kSolidCell per cell, and surface cell s's index at its cell (only where
/// that cell is solid, as find_surface_cells makes them; other entries are left as the mask says; of a cell's two
/// sides or an edge's two faces the last one's). With `planar_only` (the gather's first_hit) only surface cells whose
/// pieces lie on one plane or an edge's two (SurfaceCells::occluder_planes) are named, others left kSolidCell: the
/// direct light's shadow rays keep the mean plane of an edge's or corner's cell (whole cells there darken the light
/// near edges), the gather's rays do not (a mean plane lets them through the walls of a closed box at its edges).
inline std::vector<std::int32_t> occluder_map(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                              const SurfaceCells& surfaces, bool planar_only = false) {
  std::vector<std::int32_t> map(solid.size());
  for (std::size_t c = 0; c < solid.size(); ++c) map[c] = solid[c] != 0 ? kSolidCell : kOpenCell;
  for (std::size_t s = 0; s < surfaces.size(); ++s) {
    const std::int32_t cell = surfaces.cells[s];
    if (cell >= 0 && static_cast<std::size_t>(cell) < grid.cell_count() &&
        static_cast<std::size_t>(cell) < map.size() && solid[static_cast<std::size_t>(cell)] != 0) {
      map[static_cast<std::size_t>(cell)] =
          planar_only && surfaces.occluder_planes[s] == 0 ? kSolidCell : static_cast<std::int32_t>(s);
    }
  }
  return map;
}

/// Grid-space point of surface cell s's plane (its position; the normal is the same in grid space).
inline glm::vec3 plane_point(const GridSpec& grid, const SurfaceCells& surfaces, std::size_t s) {
  return grid.world_to_grid(surfaces.position[s]);
}

/// The other face of an edge whose cell find_surface_cells split into one surface cell per face (its entry beside s,
/// in the same cell; SurfaceCells::occluder_planes 2 or 3), or -1.
inline std::int64_t edge_partner(const SurfaceCells& surfaces, std::size_t s) {
  if (surfaces.occluder_planes[s] < 2) return -1;
  if (s + 1 < surfaces.size() && surfaces.cells[s + 1] == surfaces.cells[s]) return static_cast<std::int64_t>(s + 1);
  if (s > 0 && surfaces.cells[s - 1] == surfaces.cells[s]) return static_cast<std::int64_t>(s - 1);
  return -1;
}

/// The plane the direct light's shadow rays test at surface cell s's cell (unit normal, grid-space point): its own,
/// or at an edge's face the mean of both faces' (their normals and positions weighted by area, the first face's terms
/// first): one plane per cell, as before edges were split (whole cells at edges darken the light near them). Its
/// normal is also the direction the cell's rays leave it by (ray_start): a face's own normal at an edge points into the
/// other face's wall.
struct ShadowPlane {
  glm::vec3 normal, point;
};
inline ShadowPlane shadow_plane(const GridSpec& grid, const SurfaceCells& surfaces, std::size_t s) {
  const std::int64_t partner = edge_partner(surfaces, s);
  if (partner < 0) return {surfaces.normal[s], plane_point(grid, surfaces, s)};
  const std::size_t a = std::min(s, static_cast<std::size_t>(partner));
  const std::size_t b = std::max(s, static_cast<std::size_t>(partner));
  const float wa = surfaces.area[a], wb = surfaces.area[b];
  const glm::vec3 n(wa * surfaces.normal[a].x + wb * surfaces.normal[b].x,
                    wa * surfaces.normal[a].y + wb * surfaces.normal[b].y,
                    wa * surfaces.normal[a].z + wb * surfaces.normal[b].z);
  const float length = std::sqrt(n.x * n.x + n.y * n.y + n.z * n.z);
  const glm::vec3 pa = plane_point(grid, surfaces, a), pb = plane_point(grid, surfaces, b);
  const float w = wa + wb;
  const glm::vec3 p((wa * pa.x + wb * pb.x) / w, (wa * pa.y + wb * pb.y) / w, (wa * pa.z + wb * pb.z) / w);
  // Opposite faces would cancel, but an edge's faces are never parallel (occluder_shape).
  return {length > 0.0f && w > 0.0f ? n / length : surfaces.normal[s], w > 0.0f ? p : plane_point(grid, surfaces, s)};
}

/// llvmpipe ends a work-item's loops after 65535 iterations in all (docs/devices.md); one light costs at most
/// nx + ny + nz + 4 of them (its march, the march's set-up over three axes and the light loop; the plane test at a
/// surface cell adds work to a step, no iterations), so a work-item takes at most this many lights.
constexpr int kLoopBudget = 60000;

/// Lights per chunk: the work of one work-item. The reference sums each chunk's lights in order from zero,
/// then the chunks in order, as the device does.
inline int lights_per_chunk(const glm::ivec3& dims) {
  const long per_light = static_cast<long>(dims.x) + dims.y + dims.z + 4;
  const long chunk = kLoopBudget / per_light;
  return chunk < 1 ? 1 : static_cast<int>(chunk);
}

/// Grid-space start of surface cell `s`'s rays: its position moved along its normal (at an edge's face, the edge's
/// mean normal: shadow_plane; the grid is a uniform scale and a translation, so a world direction is the same grid
/// direction) by `ray_offset_cells`, or by half a cell
/// more at a time, up to two cells more, until the start lies in an open cell of the grid. The cells along an
/// edge or in a corner hold two or three surfaces, and one cell along their mean normal can still be solid.
inline glm::vec3 ray_start(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
                           std::size_t s, const DirectLightOptions& options) {
  const glm::vec3 g = plane_point(grid, surfaces, s);
  const glm::vec3 n = shadow_plane(grid, surfaces, s).normal;
  glm::vec3 start(0.0f);
  for (int step = 0; step <= 4; ++step) {
    const float o = options.ray_offset_cells + 0.5f * static_cast<float>(step);
    start = glm::vec3(g.x + n.x * o, g.y + n.y * o, g.z + n.z * o);
    const glm::vec3 f(std::floor(start.x), std::floor(start.y), std::floor(start.z));
    if (!(f.x >= 0.0f && f.y >= 0.0f && f.z >= 0.0f && f.x < static_cast<float>(grid.dims.x) &&
          f.y < static_cast<float>(grid.dims.y) && f.z < static_cast<float>(grid.dims.z))) {
      return start;  // outside the grid: nothing more to leave
    }
    if (!solid[grid.index(static_cast<int>(f.x), static_cast<int>(f.y), static_cast<int>(f.z))]) return start;
  }
  return start;
}

/// Grid-space end of the rays towards `light`: its position (an emitter's moved along its normal like a start);
/// for a directional light the direction towards it instead (its rays end where they leave the grid).
inline glm::vec3 ray_end(const GridSpec& grid, const Light& light, const DirectLightOptions& options) {
  if (light.type == LightType::Directional) return -light.direction;
  const glm::vec3 g = grid.world_to_grid(light.position);
  if (light.type != LightType::Emitter) return g;
  const glm::vec3& n = light.direction;
  const float o = options.ray_offset_cells;
  return glm::vec3(g.x + n.x * o, g.y + n.y * o, g.z + n.z * o);
}

/// kernels/direct.cl's build options: the chunk size, LightType's values, the occluder map's open value, the plane
/// margin (as a hexadecimal literal: exactly the host's float), whether surface cells block by their planes, and
/// correctly rounded division and sqrt where the device offers them (the host's are; without them OpenCL allows 2.5
/// and 3 ulp). Defined in direct_light.cpp.
std::string build_options(Device::Impl& impl, int lights_per_chunk, bool sub_cell_occluders);

}  // namespace irvol::direct
