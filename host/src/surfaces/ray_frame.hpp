// The frame of a surface cell's rays: where they start and how a local direction turns into a grid-space one.
// Shared by enclosed_share (surface_cells.cpp), the gather volume's ray tables on the device (gather/) and their
// C++ reference (host/src/reference/gather_reference.cpp), so that all of them march the same rays; the kernel
// (kernels/gather.cl's trace_surface_rays) takes the frames from the host.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/grid.hpp"
#include "irvol/surfaces.hpp"

namespace irvol::surfaces {

/// The ray frame of surface cell s: grid-space start (the direct light's ray start), tangents t1, t2 and normal
/// n; a local direction l becomes t1 l.x + t2 l.y + n l.z.
struct Frame {
  glm::vec3 start, t1, t2, n;
};
Frame ray_frame(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
                std::size_t s);

/// A planar surface cell's or an edge's face's gather rays start this many cells in front of its plane: from farther
/// out a face cannot see the strip of a perpendicular face nearer than that (the strip's cells then take too few
/// rays, and a closed box comes out too bright; docs/accuracy.md measures it).
constexpr float kSurfaceStartOffset = 0.1f;
/// The start's offset where a surface cell within a cell blocks by its whole cell (a corner, a sheet's edge, a curved
/// surface): from nearer, a ray meets that cell at once and takes its light, the mean of its faces.
constexpr float kSurfaceStartOffsetNearWholeCells = 0.75f;

/// The frame of the gather volume's rays, which march with sub-cell occluders: a planar surface cell's or an edge's
/// face's rays start kSurfaceStartOffset in front of its plane (kSurfaceStartOffsetNearWholeCells beside a cell that
/// blocks whole) where that point lies in an open cell, in its own cell
/// of one plane (its own cells and those of its plane let them pass) or in its edge's cell in front of the edge's
/// planes (march::starts_in_front_of); others start as ray_frame's.
Frame gather_ray_frame(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
                       std::size_t s);

/// t1 l.x + t2 l.y + n l.z, component by component in that order (the kernel's).
inline glm::vec3 frame_direction(const Frame& f, const glm::vec3& l) {
  return glm::vec3(f.t1.x * l.x + f.t2.x * l.y + f.n.x * l.z, f.t1.y * l.x + f.t2.y * l.y + f.n.y * l.z,
                   f.t1.z * l.x + f.t2.z * l.y + f.n.z * l.z);
}

}  // namespace irvol::surfaces
