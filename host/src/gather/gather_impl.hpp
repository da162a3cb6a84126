// What the gather volume's C++ references (host/src/reference/gather_reference.cpp) and its device version
// (gather_volume.cpp, kernels/gather.cl) share: the tables they both march with, computed once on the host
// (gather_tables.cpp). The surface rays' frames are surfaces/ray_frame.hpp's.
#pragma once
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/gather.hpp"
#include "irvol/grid.hpp"
#include "irvol/surfaces.hpp"

namespace irvol::gather {

/// Per cell, the surface cells a ray entering it takes its light from: (first, count), count 0, 1 or 2 (a cell
/// with two sides). A solid cell with an open face neighbour but no surface cell of its own borrows the nearest
/// surface cell among its 26 neighbours (centre to centre; ties: the lowest index), with all its sides.
std::vector<std::int32_t> surface_at_table(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                           const SurfaceCells& surfaces);

/// The probes and the other open cells (GatherRays::probe_cells and fill_cells), and per cell the probe
/// index (-1 for a cell that is not a probe).
struct ProbeLayout {
  std::vector<std::int32_t> probe_cells;
  std::vector<std::int32_t> fill_cells;
  std::vector<std::int32_t> probe_of;
};
ProbeLayout probe_layout(const GridSpec& grid, const std::vector<std::uint8_t>& solid, int lattice_stride);
/// probe_layout after a change of the solid mask within `region` (each cell's role depends on the solid cells
/// within one cell of it: the region is the changed cells grown by one): the cells of the region found again, the
/// others kept from `previous`. Equal to probe_layout on the new mask.
ProbeLayout updated_probe_layout(const GridSpec& grid, const std::vector<std::uint8_t>& solid, int lattice_stride,
                                 const ProbeLayout& previous, const std::vector<CellBox>& region);

/// The surface cell a ray along d takes from table entry (first, count) of surface_at_table (-1: none).
inline std::int32_t surface_taken(const std::int32_t* surface_at, const SurfaceCells& surfaces, std::int64_t cell,
                                  const glm::vec3& d) {
  if (cell < 0) return -1;
  const std::int32_t first = surface_at[2 * cell];
  const std::int32_t count = surface_at[2 * cell + 1];
  if (count <= 0) return -1;
  if (count == 1) return first;
  const glm::vec3& n0 = surfaces.normal[static_cast<std::size_t>(first)];
  const glm::vec3& n1 = surfaces.normal[static_cast<std::size_t>(first) + 1];
  const float d0 = n0.x * d.x + n0.y * d.y + n0.z * d.z;
  const float d1 = n1.x * d.x + n1.y * d.y + n1.z * d.z;
  return d1 < d0 ? first + 1 : first;
}

/// The surface cell a ray takes that first_hit() stopped at `hit` after passing surface cell `passed` (-1: none):
/// the hit cell's (surface_taken); where that has none (a solid cell without an open face, inside a thick shell or
/// closed geometry, reached through a surface cell in front of its plane), the passed cell's, the surface it met.
inline std::int32_t surface_taken_at_hit(const std::int32_t* surface_at, const SurfaceCells& surfaces, std::int64_t hit,
                                         std::int64_t passed, const glm::vec3& d) {
  const std::int32_t taken = surface_taken(surface_at, surfaces, hit, d);
  return taken >= 0 || hit < 0 ? taken : surface_taken(surface_at, surfaces, passed, d);
}

}  // namespace irvol::gather
