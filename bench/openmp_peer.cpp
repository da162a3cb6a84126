#include "openmp_peer.hpp"

#include <omp.h>

#include <cmath>

namespace irvol::bench {

OpenMpPeer::OpenMpPeer(const glm::ivec3& dims, const std::vector<std::uint8_t>& solid, float preservation)
    : dims_(dims), px_(dims.x + 2), py_(dims.y + 2), pz_(dims.z + 2), preservation_(preservation) {
  const std::size_t padded =
      static_cast<std::size_t>(px_) * static_cast<std::size_t>(py_) * static_cast<std::size_t>(pz_);
  a_.assign(padded * 4, 0.0f);
  b_.assign(padded * 4, 0.0f);
  std::vector<std::uint8_t> open(padded, 0);  // the halo is solid
  for (int k = 0; k < dims.z; ++k)
    for (int j = 0; j < dims.y; ++j)
      for (int i = 0; i < dims.x; ++i) {
        const std::size_t src =
            static_cast<std::size_t>(i) +
            static_cast<std::size_t>(dims.x) *
                (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(k));
        open[index(i, j, k)] = solid[src] ? 0 : 1;
      }
  // f / count(c) once per voxelization, negated for solid cells (their light is stored negated, so that a
  // neighbour's share is max(v, 0)), one value per float of the cell: the update is then one flat loop over
  // a row's floats that the compiler vectorizes without shuffles. The fourth float of every cell stays 0.
  scale_.assign(padded * 4, 0.0f);
  for (int k = 0; k < dims.z; ++k)
    for (int j = 0; j < dims.y; ++j)
      for (int i = 0; i < dims.x; ++i) {
        const std::size_t c = index(i, j, k);
        const std::size_t offsets[6] = {c - 1,
                                        c + 1,
                                        c - static_cast<std::size_t>(px_),
                                        c + static_cast<std::size_t>(px_),
                                        c - static_cast<std::size_t>(px_) * static_cast<std::size_t>(py_),
                                        c + static_cast<std::size_t>(px_) * static_cast<std::size_t>(py_)};
        int count = 0;
        for (std::size_t n : offsets) count += open[n];
        const float scale = count > 0 ? preservation_ / static_cast<float>(count) : 0.0f;
        for (int ch = 0; ch < 3; ++ch) scale_[c * 4 + static_cast<std::size_t>(ch)] = open[c] ? scale : -scale;
      }
}

void OpenMpPeer::set_source(const glm::ivec3& cell, const glm::vec3& color) {
  source_cells_.push_back(index(cell.x, cell.y, cell.z));
  source_colors_.push_back(color);
}

namespace {
// max(v, 0) by value: std::max's reference to a temporary 0 kept GCC from vectorizing the loop.
inline float positive(float v) { return v > 0.0f ? v : 0.0f; }
}  // namespace

void OpenMpPeer::step() {
  const std::ptrdiff_t sx = 4;
  const std::ptrdiff_t sy = static_cast<std::ptrdiff_t>(px_) * 4;
  const std::ptrdiff_t sz = static_cast<std::ptrdiff_t>(px_) * static_cast<std::ptrdiff_t>(py_) * 4;
  const float* a = a_.data();
  float* b = b_.data();
  const float* scale = scale_.data();
  const int floats = dims_.x * 4;
#pragma omp parallel for collapse(2) schedule(static)
  for (int k = 0; k < dims_.z; ++k) {
    for (int j = 0; j < dims_.y; ++j) {
      const std::size_t row = index(0, j, k) * 4;
      const float* p = a + row;
      float* q = b + row;
      const float* s = scale + row;
#pragma omp simd
      for (int x = 0; x < floats; ++x) {
        const float sum = positive(p[x - sx]) + positive(p[x + sx]) + positive(p[x - sy]) + positive(p[x + sy]) +
                          positive(p[x - sz]) + positive(p[x + sz]);
        q[x] = sum * s[x];
      }
    }
  }
  for (std::size_t n = 0; n < source_cells_.size(); ++n) {
    b_[source_cells_[n] * 4 + 0] = source_colors_[n].x;
    b_[source_cells_[n] * 4 + 1] = source_colors_[n].y;
    b_[source_cells_[n] * 4 + 2] = source_colors_[n].z;
  }
  std::swap(a_, b_);
}

glm::vec3 OpenMpPeer::light(int i, int j, int k) const {
  const std::size_t c = index(i, j, k) * 4;
  return {std::abs(a_[c]), std::abs(a_[c + 1]), std::abs(a_[c + 2])};
}

int OpenMpPeer::threads() const { return omp_get_max_threads(); }

}  // namespace irvol::bench
