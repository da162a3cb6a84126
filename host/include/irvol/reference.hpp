// Plain C++ versions of every kernel, written for clarity, not speed: what tests and benchmarks compare
// the OpenCL kernels against. They follow docs/method.md to the letter, in the same summation order as the kernels.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/grid.hpp"
#include "irvol/layout.hpp"
#include "irvol/simulation.hpp"

namespace irvol {

/// One kernel pass: B from A (no injection). Light is one vec3 per cell. With `visibility` (V' per cell, as
/// stored: half-rounded with half storage) the light of cells with V' < params.visibility_threshold is scaled by V'
/// (docs/method.md section 5, step 3).
void reference_diffuse(const SimulationParams& params, const glm::ivec3& dims, const std::vector<std::uint8_t>& flags,
                       const std::vector<glm::vec3>& a, std::vector<glm::vec3>& b,
                       const std::vector<float>* visibility = nullptr);

/// docs/method.md section 5, steps 1 and 2, for every cell: near' and V' from A's near and V. `light_cells` as
/// light_cells(). The lights injecting into a cell itself are not applied here: inject() does that (it is
/// the same result, since distance 0 always wins). V' is returned unrounded.
void reference_visibility(const glm::ivec3& dims, const std::vector<std::uint8_t>& flags,
                          const std::vector<glm::ivec4>& light_cells, const std::vector<float>& visibility_a,
                          const std::vector<std::int32_t>& nearest_a, std::vector<float>& visibility_b,
                          std::vector<std::int32_t>& nearest_b);

/// max |B - A| over all cells and channels (NaN if any difference is NaN).
float reference_max_abs_diff(const std::vector<glm::vec3>& a, const std::vector<glm::vec3>& b);

/// Trilinear (or normal-aware) lookup at grid-space points with unit grid-space normals; see kernels/lookup.cl.
std::vector<glm::vec3> reference_lookup(const glm::ivec3& dims, const std::vector<std::uint8_t>& flags,
                                        const std::vector<glm::vec3>& light, const std::vector<glm::vec3>& grid_points,
                                        const std::vector<glm::vec3>& grid_normals, const LookupOptions& options);

/// The whole simulation on the CPU, with the same interface as Simulation where it matters.
class ReferenceSimulation {
 public:
  ReferenceSimulation(const GridSpec& grid, std::vector<std::uint8_t> solid, const SimulationParams& params);
  void set_params(const SimulationParams& params);
  void set_lights(const std::vector<Light>& lights);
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
  /// With the visibility extension: V and the nearest light per cell (-1 for none) after the last update.
  const std::vector<float>& visibility() const { return vis_a_; }
  const std::vector<std::int32_t>& nearest() const { return near_a_; }

 private:
  void inject(std::vector<glm::vec3>& target, std::vector<float>& visibility, std::vector<std::int32_t>& nearest) const;
  void reset_visibility();
  GridSpec grid_;
  std::vector<std::uint8_t> solid_;
  std::vector<std::uint8_t> flags_;
  SimulationParams params_;
  std::vector<LightPlacement> placements_;
  Injection injection_;
  std::vector<glm::ivec4> light_cells_;
  std::vector<glm::vec3> a_, b_;
  std::vector<float> vis_a_, vis_b_;
  std::vector<std::int32_t> near_a_, near_b_;
  int updates_ = 0;
};

}  // namespace irvol
