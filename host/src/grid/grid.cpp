// Grid placement (docs/method.md section 1): cubic cells, padding on every side, the scene centred.
//
// Conventions chosen here:
// - gridToWorld = translate(origin) * scale(cell_size). world_to_grid and grid_to_world_point use the
//   origin and the cell size directly ((p - origin) / cell_size and origin + g * cell_size) whenever the
//   matrix is of that form, so the two are exact inverses up to one rounding each; a matrix with rotation
//   (built by hand) falls back to a general inverse in double precision.
// - Padding stays empty. The voxelizer's cells are closed boxes, so geometry lying exactly on the face
//   between the inner cells and a padding layer would mark that layer. Every cell is therefore made
//   kCellMargin (4e-6, relative) larger than the bare fit, which leaves the bounds about 2e-6 x (inner cells)
//   cells clear of the padding on each side: many times the rounding of world_to_grid, for scenes whose
//   coordinates are not far larger than their extent.
// - fit_grid: `resolution` cells along the longest axis, padding included; cell_size = longest extent /
//   (resolution - 2 padding), times (1 + kCellMargin). The other axes get max(1, ceil(extent / cell_size))
//   inner cells. The margin is also what keeps a whole number of cells (up to float noise of a few ulps in
//   the bounds) from gaining a cell, without ever letting the bounds overhang into the padding.
// - fit_grid_dims: the smallest cubic cell that fits every axis, times (1 + kCellMargin); axes of zero
//   extent impose nothing. Bounds of zero extent on every axis (a single point) are refused, as in fit_grid:
//   no cell size follows from them.
// - The float cell size is rounded up, never down, from the double computation.
#include "irvol/grid.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <string>

#include <glm/common.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/mat4x4.hpp>

#include "irvol/error.hpp"

namespace irvol {
namespace {

/// How much larger (relative) than the bare fit every cell is made, so the bounds stay off the padding.
constexpr double kCellMargin = 4e-6;

/// True when `m` is translate(origin) * scale(cell_size) exactly, the form fit_grid produces.
bool is_axis_aligned(const glm::mat4& m, float cell_size) {
  for (int column = 0; column < 3; ++column) {
    for (int row = 0; row < 4; ++row) {
      const float expected = row == column ? cell_size : 0.0f;
      if (m[column][row] != expected) return false;
    }
  }
  return m[3][3] == 1.0f;
}

std::string describe(const glm::dvec3& v) {
  std::ostringstream out;
  out.precision(9);
  out << "(" << v.x << ", " << v.y << ", " << v.z << ")";
  return out.str();
}

/// Throws UsageError unless `bounds` is non-empty and finite; `what` names the caller.
void check_bounds(const Bounds& bounds, const char* what) {
  if (bounds.empty()) throw UsageError(std::string(what) + ": the scene bounds are empty (no triangles)");
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(bounds.lo[a]) || !std::isfinite(bounds.hi[a])) {
      throw UsageError(std::string(what) + ": the scene bounds are not finite: " + describe(bounds.lo) + " .. " +
                       describe(bounds.hi));
    }
  }
}

/// Places `dims` cubic cells of `cell_size` so that the bounds' centre is the grid's centre.
GridSpec centred_grid(const Bounds& bounds, const glm::ivec3& dims, double cell_size, const char* what) {
  if (!(cell_size > 0.0) || !std::isfinite(cell_size) || static_cast<float>(cell_size) <= 0.0f ||
      !std::isfinite(static_cast<float>(cell_size))) {
    std::ostringstream out;
    out << what << ": the cell size " << cell_size << " is zero or not finite (bounds " << describe(bounds.lo) << " .. "
        << describe(bounds.hi) << ")";
    throw UsageError(out.str());
  }
  // Round the stored (float) cell size up, never down, so the cells still cover the bounds plus padding.
  float cell_size_f = static_cast<float>(cell_size);
  if (static_cast<double>(cell_size_f) < cell_size) {
    cell_size_f = std::nextafter(cell_size_f, std::numeric_limits<float>::infinity());
  }
  const double cell = static_cast<double>(cell_size_f);
  const glm::dvec3 centre = (glm::dvec3(bounds.lo) + glm::dvec3(bounds.hi)) * 0.5;
  const glm::dvec3 origin = centre - glm::dvec3(dims) * (0.5 * cell);
  const glm::dvec3 far_corner = origin + glm::dvec3(dims) * cell;
  const glm::vec3 origin_f(origin);
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(origin_f[a]) || !std::isfinite(static_cast<float>(far_corner[a]))) {
      throw UsageError(std::string(what) + ": the grid's corners " + describe(origin) + " .. " + describe(far_corner) +
                       " do not fit in single precision");
    }
  }
  GridSpec grid;
  grid.dims = dims;
  grid.cell_size = cell_size_f;
  grid.grid_to_world = glm::scale(glm::translate(glm::mat4(1.0f), origin_f), glm::vec3(grid.cell_size));
  return grid;
}

}  // namespace

glm::vec3 GridSpec::world_to_grid(const glm::vec3& p) const {
  if (is_axis_aligned(grid_to_world, cell_size)) {
    const glm::vec3 origin(grid_to_world[3]);
    return glm::vec3((p.x - origin.x) / cell_size, (p.y - origin.y) / cell_size, (p.z - origin.z) / cell_size);
  }
  const glm::dvec4 g = glm::inverse(glm::dmat4(grid_to_world)) * glm::dvec4(glm::dvec3(p), 1.0);
  return glm::vec3(glm::dvec3(g) / g.w);
}

glm::vec3 GridSpec::grid_to_world_point(const glm::vec3& g) const {
  if (is_axis_aligned(grid_to_world, cell_size)) {
    const glm::vec3 origin(grid_to_world[3]);
    return glm::vec3(origin.x + g.x * cell_size, origin.y + g.y * cell_size, origin.z + g.z * cell_size);
  }
  const glm::dvec4 w = glm::dmat4(grid_to_world) * glm::dvec4(glm::dvec3(g), 1.0);
  return glm::vec3(glm::dvec3(w) / w.w);
}

GridSpec fit_grid(const Bounds& bounds, int resolution, int padding) {
  if (padding < 0) throw UsageError("fit_grid: padding must be >= 0, got " + std::to_string(padding));
  const std::int64_t inner_cells = std::int64_t{resolution} - 2 * std::int64_t{padding};
  if (inner_cells < 1) {
    throw UsageError("fit_grid: resolution " + std::to_string(resolution) + " leaves no cell inside a padding of " +
                     std::to_string(padding) + " (need resolution >= " + std::to_string(2 * std::int64_t{padding} + 1) +
                     ")");
  }
  check_bounds(bounds, "fit_grid");
  const glm::dvec3 extent = glm::dvec3(bounds.hi) - glm::dvec3(bounds.lo);
  int longest = 0;
  for (int a = 1; a < 3; ++a) {
    if (extent[a] > extent[longest]) longest = a;
  }
  const double cell_size = extent[longest] / static_cast<double>(inner_cells) * (1.0 + kCellMargin);
  if (!(cell_size > 0.0)) {
    throw UsageError("fit_grid: the scene bounds " + describe(bounds.lo) + " .. " + describe(bounds.hi) +
                     " have zero extent on every axis");
  }
  glm::ivec3 dims;
  for (int a = 0; a < 3; ++a) {
    const double ratio = extent[a] / cell_size;
    // Never more than the longest axis, whatever rounding does to a tie.
    const double inner = std::clamp(std::ceil(ratio), 1.0, static_cast<double>(inner_cells));
    dims[a] = a == longest ? resolution : static_cast<int>(inner) + 2 * padding;
  }
  return centred_grid(bounds, dims, cell_size, "fit_grid");
}

GridSpec fit_grid_dims(const Bounds& bounds, const glm::ivec3& dims, int padding) {
  if (padding < 0) throw UsageError("fit_grid_dims: padding must be >= 0, got " + std::to_string(padding));
  for (int a = 0; a < 3; ++a) {
    if (std::int64_t{dims[a]} < 2 * std::int64_t{padding} + 1) {
      throw UsageError("fit_grid_dims: grid size " + std::to_string(dims.x) + "x" + std::to_string(dims.y) + "x" +
                       std::to_string(dims.z) + " leaves no cell inside a padding of " + std::to_string(padding) +
                       " on axis " + "xyz"[a] + " (need >= " + std::to_string(2 * std::int64_t{padding} + 1) + ")");
    }
  }
  check_bounds(bounds, "fit_grid_dims");
  const glm::dvec3 extent = glm::dvec3(bounds.hi) - glm::dvec3(bounds.lo);
  double cell_size = 0.0;
  for (int a = 0; a < 3; ++a) {
    cell_size = std::max(cell_size, extent[a] / static_cast<double>(std::int64_t{dims[a]} - 2 * std::int64_t{padding}));
  }
  cell_size *= 1.0 + kCellMargin;
  if (!(cell_size > 0.0)) {
    throw UsageError("fit_grid_dims: the scene bounds " + describe(bounds.lo) + " .. " + describe(bounds.hi) +
                     " have zero extent on every axis");
  }
  return centred_grid(bounds, dims, cell_size, "fit_grid_dims");
}

void world_to_grid_samples(const GridSpec& grid, const std::vector<glm::vec3>& points,
                           const std::vector<glm::vec3>& normals, std::vector<glm::vec3>& grid_points,
                           std::vector<glm::vec3>& grid_normals) {
  grid_points.resize(points.size());
  grid_normals.assign(points.size(), glm::vec3(0.0f));
  const glm::vec3 origin = grid.world_to_grid(glm::vec3(0.0f));
  for (std::size_t p = 0; p < points.size(); ++p) {
    grid_points[p] = grid.world_to_grid(points[p]);
    if (p < normals.size()) {
      // Grid space is a uniform scaling and translation of world space, so directions keep their direction.
      const glm::vec3 d = grid.world_to_grid(normals[p]) - origin;
      const float length = std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
      if (length > 0.0f && std::isfinite(length)) grid_normals[p] = d / length;
    }
  }
}

std::size_t CellBox::cell_count() const {
  if (empty()) return 0;
  return static_cast<std::size_t>(hi.x - lo.x + 1) * static_cast<std::size_t>(hi.y - lo.y + 1) *
         static_cast<std::size_t>(hi.z - lo.z + 1);
}

std::string CellBox::describe() const {
  return "[" + std::to_string(lo.x) + "," + std::to_string(lo.y) + "," + std::to_string(lo.z) + "]-[" +
         std::to_string(hi.x) + "," + std::to_string(hi.y) + "," + std::to_string(hi.z) + "]";
}

CellBox whole_grid(const glm::ivec3& dims) { return CellBox{glm::ivec3(0), dims - glm::ivec3(1)}; }

namespace {

/// Whether the boxes overlap or touch (share a face, edge or corner, or lie side by side).
bool overlap_or_touch(const CellBox& a, const CellBox& b) {
  for (int axis = 0; axis < 3; ++axis) {
    if (a.hi[axis] + 1 < b.lo[axis] || b.hi[axis] + 1 < a.lo[axis]) return false;
  }
  return true;
}

std::vector<CellBox> merged(std::vector<CellBox> boxes) {
  boxes.erase(std::remove_if(boxes.begin(), boxes.end(), [](const CellBox& b) { return b.empty(); }), boxes.end());
  bool changed = true;
  while (changed) {
    changed = false;
    for (std::size_t a = 0; a < boxes.size() && !changed; ++a) {
      for (std::size_t b = a + 1; b < boxes.size(); ++b) {
        if (!overlap_or_touch(boxes[a], boxes[b])) continue;
        boxes[a].lo = glm::min(boxes[a].lo, boxes[b].lo);
        boxes[a].hi = glm::max(boxes[a].hi, boxes[b].hi);
        boxes.erase(boxes.begin() + static_cast<std::ptrdiff_t>(b));
        changed = true;
        break;
      }
    }
  }
  // In a fixed order whatever the input's: lowest corner first.
  std::sort(boxes.begin(), boxes.end(), [](const CellBox& a, const CellBox& b) {
    if (a.lo.z != b.lo.z) return a.lo.z < b.lo.z;
    if (a.lo.y != b.lo.y) return a.lo.y < b.lo.y;
    return a.lo.x < b.lo.x;
  });
  return boxes;
}

CellBox clamped(CellBox box, const glm::ivec3& dims) {
  box.lo = glm::max(box.lo, glm::ivec3(0));
  box.hi = glm::min(box.hi, dims - glm::ivec3(1));
  return box;
}

}  // namespace

std::vector<CellBox> grown_and_merged(std::vector<CellBox> boxes, int cells, const glm::ivec3& dims) {
  for (CellBox& box : boxes) {
    if (box.empty()) continue;
    box.lo -= glm::ivec3(cells);
    box.hi += glm::ivec3(cells);
    box = clamped(box, dims);
  }
  return merged(std::move(boxes));
}

std::vector<CellBox> snapped_to_bricks(std::vector<CellBox> boxes, int brick, const glm::ivec3& dims) {
  for (CellBox& box : boxes) {
    if (box.empty()) continue;
    box.lo = (box.lo / brick) * brick;
    box.hi = (box.hi / brick) * brick + glm::ivec3(brick - 1);
    box = clamped(box, dims);
  }
  return merged(std::move(boxes));
}

bool in_boxes(const std::vector<CellBox>& boxes, int i, int j, int k) {
  for (const CellBox& b : boxes) {
    if (i >= b.lo.x && i <= b.hi.x && j >= b.lo.y && j <= b.hi.y && k >= b.lo.z && k <= b.hi.z) return true;
  }
  return false;
}

std::size_t cell_count(const std::vector<CellBox>& boxes) {
  std::size_t n = 0;
  for (const CellBox& b : boxes) n += b.cell_count();
  return n;
}

}  // namespace irvol
