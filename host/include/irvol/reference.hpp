// Plain C++ versions of every kernel, written for clarity, not speed: what tests and benchmarks compare
// the OpenCL kernels against. They follow METHOD.md to the letter, in the same summation order as the kernels.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/grid.hpp"
#include "irvol/simulation.hpp"

namespace irvol {

/// The 26 neighbour offsets in the kernels' order: 6 faces, 12 edges, 8 corners.
const std::array<glm::ivec3, 26>& neighbour_offsets();

/// Per-cell flag byte as the kernels read it: bit 7 solid, bits 0..4 count(c) for `neighbours`.
std::vector<std::uint8_t> cell_flags(const glm::ivec3& dims, const std::vector<std::uint8_t>& solid, int neighbours);

/// The float value half storage keeps of x: clamped to 65504, rounded to nearest even half.
float round_to_half(float x);

/// One kernel pass: B from A (no injection). Light is one vec3 per cell.
void reference_diffuse(const SimulationParams& params, const glm::ivec3& dims, const std::vector<std::uint8_t>& flags,
                       const std::vector<glm::vec3>& a, std::vector<glm::vec3>& b);

/// max |B - A| over all cells and channels (NaN if any difference is NaN).
float reference_max_abs_diff(const std::vector<glm::vec3>& a, const std::vector<glm::vec3>& b);

/// Trilinear (or normal-aware) lookup at grid-space points with unit grid-space normals; see kernels/lookup.cl.
std::vector<glm::vec3> reference_lookup(const glm::ivec3& dims, const std::vector<std::uint8_t>& flags,
                                        const std::vector<glm::vec3>& light, const std::vector<glm::vec3>& grid_points,
                                        const std::vector<glm::vec3>& grid_normals, const LookupOptions& options);

/// Grid-space points and unit grid-space normals (zero where none) for lookups of world points.
void world_to_grid_samples(const GridSpec& grid, const std::vector<glm::vec3>& points,
                           const std::vector<glm::vec3>& normals, std::vector<glm::vec3>& grid_points,
                           std::vector<glm::vec3>& grid_normals);

/// The whole simulation on the CPU, with the same interface as Simulation where it matters.
class ReferenceSimulation {
 public:
  ReferenceSimulation(const GridSpec& grid, std::vector<std::uint8_t> solid, const SimulationParams& params);
  void set_params(const SimulationParams& params);
  void set_lights(const std::vector<PointLight>& lights);
  void reset();
  void step(int updates = 1);
  float step_measuring_change();
  const std::vector<glm::vec3>& light() const { return a_; }
  /// Three floats per cell, like Simulation::download_light().
  std::vector<float> light_flat() const;
  std::vector<glm::vec3> lookup(const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                const LookupOptions& options) const;
  const std::vector<LightPlacement>& light_placements() const { return placements_; }
  int updates_run() const { return updates_; }

 private:
  void inject(std::vector<glm::vec3>& target) const;
  GridSpec grid_;
  std::vector<std::uint8_t> solid_;
  std::vector<std::uint8_t> flags_;
  SimulationParams params_;
  std::vector<LightPlacement> placements_;
  Injection injection_;
  std::vector<glm::vec3> a_, b_;
  int updates_ = 0;
};

}  // namespace irvol
