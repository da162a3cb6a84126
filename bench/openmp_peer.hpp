// What a user would write instead of OpenCL: the contribution kernel in plain C++, multithreaded with OpenMP
// and written for speed: a padded grid with a solid halo (no bounds tests), solid cells' light stored negated so
// that a neighbour's share is max(v, 0) (the kernels' trick), f / count(c) precomputed per float, and each row
// one flat loop over its floats that the compiler vectorizes (AVX-512 with -march=native). The static schedule
// gives each thread the same rows every update. Same results as the C++ reference, bit for bit.
#pragma once
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

namespace irvol::bench {

/// A grid stored with a one-cell halo: four floats per cell (RGB and 0), negated in solid cells.
class OpenMpPeer {
 public:
  OpenMpPeer(const glm::ivec3& dims, const std::vector<std::uint8_t>& solid, float preservation);
  /// Sets a light cell (held source), interior coordinates.
  void set_source(const glm::ivec3& cell, const glm::vec3& color);
  /// One update of the contribution kernel (6 neighbours) followed by the injection of the sources.
  void step();
  /// Light of interior cell (i, j, k).
  glm::vec3 light(int i, int j, int k) const;
  int threads() const;

 private:
  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i + 1) +
           static_cast<std::size_t>(px_) *
               (static_cast<std::size_t>(j + 1) + static_cast<std::size_t>(py_) * static_cast<std::size_t>(k + 1));
  }
  glm::ivec3 dims_;
  int px_, py_, pz_;
  float preservation_;
  std::vector<float> a_, b_;  // 4 floats per padded cell
  std::vector<float> scale_;  // per float: f / count(c), negated in solid cells, 0 in the fourth
  std::vector<std::size_t> source_cells_;
  std::vector<glm::vec3> source_colors_;
};

}  // namespace irvol::bench
