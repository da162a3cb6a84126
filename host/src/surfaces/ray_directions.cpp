// The directions of the rays that surface cells and probes cast (enclosed_share, the gather volume), and the frame
// that turns a surface cell's local directions into grid-space ones (ray_frame.hpp).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "irvol/error.hpp"
#include "irvol/surfaces.hpp"
#include "surfaces/direct_light_impl.hpp"
#include "surfaces/march.hpp"
#include "surfaces/ray_frame.hpp"

namespace irvol {

std::vector<glm::vec3> cosine_ray_directions(int rays) {
  if (rays < 1) throw UsageError("cosine_ray_directions: at least one ray");
  std::vector<glm::vec3> local(static_cast<std::size_t>(rays));
  const double golden_angle = 3.14159265358979323846 * (3.0 - std::sqrt(5.0));
  for (int r = 0; r < rays; ++r) {
    const double radius = std::sqrt((r + 0.5) / rays);
    const double phi = golden_angle * r;
    local[static_cast<std::size_t>(r)] =
        glm::vec3(static_cast<float>(radius * std::cos(phi)), static_cast<float>(radius * std::sin(phi)),
                  static_cast<float>(std::sqrt(std::max(0.0, 1.0 - radius * radius))));
  }
  return local;
}

std::vector<glm::vec3> sphere_ray_directions(int rays) {
  if (rays < 1) throw UsageError("sphere_ray_directions: at least one ray");
  std::vector<glm::vec3> dirs(static_cast<std::size_t>(rays));
  const double golden_angle = 3.14159265358979323846 * (3.0 - std::sqrt(5.0));
  for (int r = 0; r < rays; ++r) {
    const double z = 1.0 - 2.0 * (r + 0.5) / rays;
    const double radius = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden_angle * r;
    glm::dvec3 d(radius * std::cos(phi), radius * std::sin(phi), z);
    d /= std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    dirs[static_cast<std::size_t>(r)] = glm::vec3(d);
  }
  return dirs;
}

namespace surfaces {

Frame ray_frame(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
                std::size_t s) {
  DirectLightOptions options;
  options.sub_cell_occluders = false;
  Frame f;
  f.start = direct::ray_start(grid, solid, surfaces, s, options);
  f.n = surfaces.normal[s];
  const glm::vec3 helper = std::fabs(f.n.x) < 0.9f ? glm::vec3(1.0f, 0.0f, 0.0f) : glm::vec3(0.0f, 1.0f, 0.0f);
  f.t1 = glm::normalize(glm::cross(f.n, helper));
  f.t2 = glm::cross(f.n, f.t1);
  return f;
}

namespace {

/// Whether a surface cell among those of cell (i, j, k) and its 26 neighbours blocks rays by its whole cell
/// (SurfaceCells::occluder_planes 0: a corner, a sheet's edge, a curved surface). Surface cells are in ascending cell
/// order, so each cell's are found by binary search.
bool whole_cell_surface_near(const GridSpec& grid, const SurfaceCells& surfaces, const glm::ivec3& c) {
  for (int dk = -1; dk <= 1; ++dk) {
    for (int dj = -1; dj <= 1; ++dj) {
      for (int di = -1; di <= 1; ++di) {
        const glm::ivec3 q(c.x + di, c.y + dj, c.z + dk);
        if (!grid.inside(q.x, q.y, q.z)) continue;
        const auto cell = static_cast<std::int32_t>(grid.index(q.x, q.y, q.z));
        auto it = std::lower_bound(surfaces.cells.begin(), surfaces.cells.end(), cell);
        for (; it != surfaces.cells.end() && *it == cell; ++it) {
          if (surfaces.occluder_planes[static_cast<std::size_t>(it - surfaces.cells.begin())] == 0) return true;
        }
      }
    }
  }
  return false;
}

}  // namespace

Frame gather_ray_frame(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
                       std::size_t s) {
  Frame f = ray_frame(grid, solid, surfaces, s);
  const int kind = surfaces.occluder_planes[s];
  if (kind < 1 || kind > 3) return f;
  const glm::vec3 g = direct::plane_point(grid, surfaces, s);
  const glm::vec3& n = surfaces.normal[s];
  const auto own = static_cast<std::size_t>(surfaces.cells[s]);
  const glm::ivec3 own_cell(
      static_cast<int>(own % static_cast<std::size_t>(grid.dims.x)),
      static_cast<int>(own / static_cast<std::size_t>(grid.dims.x) % static_cast<std::size_t>(grid.dims.y)),
      static_cast<int>(own / (static_cast<std::size_t>(grid.dims.x) * static_cast<std::size_t>(grid.dims.y))));
  // Beside a cell that blocks whole, a start this near would meet all of that cell at once and take its mixed light.
  const float offset =
      whole_cell_surface_near(grid, surfaces, own_cell) ? kSurfaceStartOffsetNearWholeCells : kSurfaceStartOffset;
  const glm::vec3 start(g.x + n.x * offset, g.y + n.y * offset, g.z + n.z * offset);
  const glm::vec3 c(std::floor(start.x), std::floor(start.y), std::floor(start.z));
  if (!(c.x >= 0.0f && c.y >= 0.0f && c.z >= 0.0f && c.x < static_cast<float>(grid.dims.x) &&
        c.y < static_cast<float>(grid.dims.y) && c.z < static_cast<float>(grid.dims.z))) {
    return f;
  }
  const std::size_t cell = grid.index(static_cast<int>(c.x), static_cast<int>(c.y), static_cast<int>(c.z));
  if (solid[cell] == 0) {
    f.start = start;
  } else if (cell == static_cast<std::size_t>(surfaces.cells[s])) {
    // In its own cell: a plane's start lies in front of it; an edge's face's only where the march may pass the edge's
    // planes from there (march::starts_in_front: in the open space beside the edge).
    if (march::starts_in_front_of(kind, march::hit_planes_of(grid, surfaces, s), start)) f.start = start;
  }
  return f;
}

}  // namespace surfaces

}  // namespace irvol
