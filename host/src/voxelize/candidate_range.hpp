// The voxelizer's candidate cells along one axis, shared by the voxelizers (host/src/voxelize/voxelize.cpp,
// mirrored by kernels/voxelize.cl) and the surface cells (host/src/surfaces/surface_cells.cpp), so both visit the same
// cells for the same grid-space floats.
#pragma once
#include <cmath>

namespace irvol::voxelize {

/// The candidate cells of one axis, [first, last], for grid-space coordinates spanning [lo, hi] on a grid
/// of n cells. Cell c is the closed interval [c, c+1], so a coordinate exactly on the plane x = i touches
/// cells i-1 and i: the smallest cell touched is ceil(lo) - 1, the largest floor(hi). Computed in float and
/// clamped before conversion, like the kernel. Returns false when the range is empty.
inline bool candidate_range(float lo, float hi, int n, int& first, int& last) {
  float first_f = std::ceil(lo) - 1.0f;
  float last_f = std::floor(hi);
  first_f = first_f > 0.0f ? first_f : 0.0f;
  const float top = static_cast<float>(n - 1);
  last_f = last_f < top ? last_f : top;
  if (first_f > last_f) return false;
  first = static_cast<int>(first_f);
  last = static_cast<int>(last_f);
  return true;
}

}  // namespace irvol::voxelize
