// Voxelization (docs/method.md section 2): cells whose box overlaps a triangle become solid.
#pragma once
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/grid.hpp"
#include "irvol/scene.hpp"

namespace irvol {

class Device;

/// Exact triangle/box overlap by the separating-axis test (Akenine-Moller 2001). Boxes are closed: a
/// triangle touching a face, edge or corner overlaps. Degenerate triangles (segments, points) are handled.
bool triangle_box_overlap(const glm::vec3 triangle[3], const glm::vec3& box_centre, const glm::vec3& box_half);

/// The scene's triangles in grid space (three vec3 per triangle). CPU and device voxelizers both consume
/// exactly these floats, so they agree bit for bit.
std::vector<glm::vec3> grid_space_triangles(const Scene& scene, const GridSpec& grid);

/// Voxelizes grid-space `triangles` (grid_space_triangles) into the cells of `box` alone: one byte per cell of the
/// box, x fastest, equal to those cells of the whole grid's mask (each cell's value depends only on the triangles
/// overlapping it). Re-voxelizes the region a moved object covers. UsageError for a box that leaves the grid.
std::vector<std::uint8_t> voxelize_box_reference(const std::vector<glm::vec3>& triangles, const glm::ivec3& dims,
                                                 const CellBox& box);
/// The same on `device` (kernels/voxelize.cl).
std::vector<std::uint8_t> voxelize_box_on_device(Device& device, const std::vector<glm::vec3>& triangles,
                                                 const glm::ivec3& dims, const CellBox& box);

/// Plain C++ voxelizer: one byte per cell (x-fastest), 1 = solid.
std::vector<std::uint8_t> voxelize_reference(const Scene& scene, const GridSpec& grid);

/// The same voxelization as an OpenCL kernel (kernels/voxelize.cl) on `device`.
std::vector<std::uint8_t> voxelize_on_device(Device& device, const Scene& scene, const GridSpec& grid);

/// Marks as solid every non-solid cell not 6-connected to the grid's border through non-solid cells
/// (the interior of closed models).
void fill_interior(std::vector<std::uint8_t>& solid, const glm::ivec3& dims);

}  // namespace irvol
