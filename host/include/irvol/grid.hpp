// The grid of docs/method.md section 1: cubic cells, x-fastest storage, gridToWorld matrix.
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <glm/common.hpp>
#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include "irvol/scene.hpp"

namespace irvol {

/// Dimensions and placement of a grid. Cell (i,j,k) covers grid-space [i,i+1)x[j,j+1)x[k,k+1).
struct GridSpec {
  glm::ivec3 dims{0};
  glm::mat4 grid_to_world{1.0f};  ///< column-major (GLM); written row-major to grid.json
  float cell_size = 0.0f;         ///< world units per cell edge (cells are cubic)

  std::size_t cell_count() const {
    return static_cast<std::size_t>(dims.x) * static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(dims.z);
  }
  /// index = i + nx * (j + ny * k)
  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i) +
           static_cast<std::size_t>(dims.x) *
               (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(k));
  }
  bool inside(int i, int j, int k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < dims.x && j < dims.y && k < dims.z;
  }
  glm::vec3 world_to_grid(const glm::vec3& p) const;
  glm::vec3 grid_to_world_point(const glm::vec3& g) const;
};

/// A box of cells, [lo, hi] inclusive along each axis.
struct CellBox {
  glm::ivec3 lo{0};
  glm::ivec3 hi{-1};
  bool empty() const { return lo.x > hi.x || lo.y > hi.y || lo.z > hi.z; }
  std::size_t cell_count() const;
  std::string describe() const;  ///< "[x,y,z]-[x,y,z]"
};
/// Every cell of a grid of `dims`.
CellBox whole_grid(const glm::ivec3& dims);

/// The boxes grown by `cells` on every side and clamped to a grid of `dims`, then merged until no two overlap or
/// touch (each merge takes the two boxes' bounding box). Empty boxes are dropped.
std::vector<CellBox> grown_and_merged(std::vector<CellBox> boxes, int cells, const glm::ivec3& dims);
/// Each box grown outwards to multiples of `brick` cells (clamped to the grid), then merged as above.
std::vector<CellBox> snapped_to_bricks(std::vector<CellBox> boxes, int brick, const glm::ivec3& dims);
/// The cells of `regions` (boxes starting on multiples of `brick`) for which changed(linear index) holds, as a box
/// per brick of `brick` cells around those of the brick, merged as grown_and_merged leaves them.
template <class Changed>
std::vector<CellBox> changed_boxes(const glm::ivec3& dims, int brick, const std::vector<CellBox>& regions,
                                   Changed&& changed) {
  std::vector<CellBox> out;
  for (const CellBox& region : regions) {
    for (int bz = region.lo.z; bz <= region.hi.z; bz += brick) {
      for (int by = region.lo.y; by <= region.hi.y; by += brick) {
        for (int bx = region.lo.x; bx <= region.hi.x; bx += brick) {
          CellBox found;
          for (int k = bz; k <= std::min(bz + brick - 1, region.hi.z); ++k) {
            for (int j = by; j <= std::min(by + brick - 1, region.hi.y); ++j) {
              const std::size_t row = static_cast<std::size_t>(dims.x) *
                                      (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(k));
              for (int i = bx; i <= std::min(bx + brick - 1, region.hi.x); ++i) {
                if (!changed(row + static_cast<std::size_t>(i))) continue;
                if (found.empty()) {
                  found.lo = found.hi = glm::ivec3(i, j, k);
                } else {
                  found.lo = glm::min(found.lo, glm::ivec3(i, j, k));
                  found.hi = glm::max(found.hi, glm::ivec3(i, j, k));
                }
              }
            }
          }
          if (!found.empty()) out.push_back(found);
        }
      }
    }
  }
  return grown_and_merged(std::move(out), 0, dims);
}

/// Whether cell (i, j, k) lies in one of the boxes.
bool in_boxes(const std::vector<CellBox>& boxes, int i, int j, int k);
/// The cells the boxes cover (merged boxes do not overlap).
std::size_t cell_count(const std::vector<CellBox>& boxes);

/// Fits a grid to `bounds` with `padding` empty cells on every side and `resolution` cells along the
/// longest axis (padding included); the scene is centred in the grid. Cells are made a few ulps (4e-6
/// relative) larger than the bare fit, so geometry lying exactly on the bounds never touches the padding
/// (the voxelizer's boxes are closed). An axis of zero extent gets one inner cell. Throws UsageError on
/// resolution < 2*padding+1, empty, non-finite or all-zero-extent bounds.
GridSpec fit_grid(const Bounds& bounds, int resolution, int padding = 1);

/// Fits a grid of exactly `dims` cells (each >= 2*padding+1) with cubic cells: the cell size is the smallest
/// that fits the bounds plus padding on every axis (with the same margin as fit_grid); the scene is centred.
GridSpec fit_grid_dims(const Bounds& bounds, const glm::ivec3& dims, int padding = 1);

/// Grid-space points and unit grid-space normals (zero where none) for lookups of world points; the device
/// lookup and the reference take the same floats from here.
void world_to_grid_samples(const GridSpec& grid, const std::vector<glm::vec3>& points,
                           const std::vector<glm::vec3>& normals, std::vector<glm::vec3>& grid_points,
                           std::vector<glm::vec3>& grid_normals);

}  // namespace irvol
