#include "openmp_peer.hpp"

#include <omp.h>

namespace irvol::bench {

OpenMpPeer::OpenMpPeer(const glm::ivec3& dims, const std::vector<std::uint8_t>& solid, float preservation)
    : dims_(dims), px_(dims.x + 2), py_(dims.y + 2), pz_(dims.z + 2), preservation_(preservation) {
  const std::size_t padded = static_cast<std::size_t>(px_) * static_cast<std::size_t>(py_) * static_cast<std::size_t>(pz_);
  a_.assign(padded * 4, 0.0f);
  b_.assign(padded * 4, 0.0f);
  inverse_count_.assign(padded, 0.0f);
  for (int k = 0; k < dims.z; ++k)
    for (int j = 0; j < dims.y; ++j)
      for (int i = 0; i < dims.x; ++i) {
        const std::size_t src = static_cast<std::size_t>(i) + static_cast<std::size_t>(dims.x) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(k));
        const float open = solid[src] ? 0.0f : 1.0f;
        a_[index(i, j, k) * 4 + 3] = open;
        b_[index(i, j, k) * 4 + 3] = open;
      }
  // 1 / count(c) once per voxelization, so the update multiplies instead of dividing.
  for (int k = 0; k < dims.z; ++k)
    for (int j = 0; j < dims.y; ++j)
      for (int i = 0; i < dims.x; ++i) {
        const std::size_t c = index(i, j, k);
        const std::size_t offsets[6] = {c - 1, c + 1, c - static_cast<std::size_t>(px_), c + static_cast<std::size_t>(px_),
                                        c - static_cast<std::size_t>(px_) * static_cast<std::size_t>(py_),
                                        c + static_cast<std::size_t>(px_) * static_cast<std::size_t>(py_)};
        float count = 0.0f;
        for (std::size_t n : offsets) count += a_[n * 4 + 3];
        inverse_count_[c] = count > 0.0f ? preservation_ / count : 0.0f;
      }
}

void OpenMpPeer::set_source(const glm::ivec3& cell, const glm::vec3& color) {
  source_cells_.push_back(index(cell.x, cell.y, cell.z));
  source_colors_.push_back(color);
}

void OpenMpPeer::step() {
  const std::ptrdiff_t sx = 4;
  const std::ptrdiff_t sy = static_cast<std::ptrdiff_t>(px_) * 4;
  const std::ptrdiff_t sz = static_cast<std::ptrdiff_t>(px_) * static_cast<std::ptrdiff_t>(py_) * 4;
  const float* a = a_.data();
  float* b = b_.data();
  const float* inverse = inverse_count_.data();
  const int nx = dims_.x;
#pragma omp parallel for collapse(2) schedule(static)
  for (int k = 0; k < dims_.z; ++k) {
    for (int j = 0; j < dims_.y; ++j) {
      const std::size_t row = index(0, j, k);
      for (int i = 0; i < nx; ++i) {
        const std::size_t c = row + static_cast<std::size_t>(i);
        const float* p = a + c * 4;
        const float scale = inverse[c];
        for (int ch = 0; ch < 3; ++ch) {
          const float s = p[-sx + ch] * p[-sx + 3] + p[sx + ch] * p[sx + 3] + p[-sy + ch] * p[-sy + 3] +
                          p[sy + ch] * p[sy + 3] + p[-sz + ch] * p[-sz + 3] + p[sz + ch] * p[sz + 3];
          b[c * 4 + ch] = s * scale;
        }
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
  return {a_[c], a_[c + 1], a_[c + 2]};
}

int OpenMpPeer::threads() const { return omp_get_max_threads(); }

}  // namespace irvol::bench
