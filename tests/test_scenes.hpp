// Small hand-made grids, lights and scene pieces shared by the tests.
#pragma once
#include <cstdint>
#include <random>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>

#include "irvol/grid.hpp"
#include "irvol/reference.hpp"
#include "irvol/scene.hpp"
#include "irvol/simulation.hpp"

namespace irvol::test {

/// Appends the quad a, b, c, d as the two triangles (a, b, c) and (a, c, d) of material `material`: counter-clockwise
/// seen from its front, the side its normal (b - a) x (c - a) points to (whether the back counts too is the
/// material's double_sided).
inline void add_quad(Scene& scene, const glm::vec3& a, const glm::vec3& b, const glm::vec3& c, const glm::vec3& d,
                     std::uint32_t material = 0) {
  const auto first = static_cast<std::uint32_t>(scene.positions.size());
  scene.positions.insert(scene.positions.end(), {a, b, c, d});
  scene.indices.insert(scene.indices.end(), {first, first + 1, first + 2, first, first + 2, first + 3});
  scene.triangle_material.insert(scene.triangle_material.end(), {material, material});
}

/// A grid of `dims` unit cells at the origin (grid space == world space).
inline GridSpec unit_grid(const glm::ivec3& dims) {
  GridSpec g;
  g.dims = dims;
  g.cell_size = 1.0f;
  g.grid_to_world = glm::mat4(1.0f);
  return g;
}

/// Random solid mask with probability `p` per cell, fixed seed.
inline std::vector<std::uint8_t> random_mask(const GridSpec& g, double p, unsigned seed) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution solid(p);
  std::vector<std::uint8_t> mask(g.cell_count());
  for (auto& m : mask) m = solid(rng) ? 1 : 0;
  return mask;
}

/// A light at the centre of cell c (unit grid).
inline Light light_at_cell(const glm::ivec3& c, const glm::vec3& color) {
  Light l;
  l.position = glm::vec3(c) + glm::vec3(0.5f);
  l.color = color;
  return l;
}

/// Random lights: some anywhere (solid cells included), one at the border, two sharing a cell, one outside.
inline std::vector<Light> random_lights(const GridSpec& g, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<Light> lights;
  for (int n = 0; n < 5; ++n) {
    Light l;
    l.position = glm::vec3(u(rng) * static_cast<float>(g.dims.x), u(rng) * static_cast<float>(g.dims.y),
                           u(rng) * static_cast<float>(g.dims.z));
    l.color = glm::vec3(u(rng) * 8.0f, u(rng) * 4.0f, u(rng) * 100.0f);
    lights.push_back(l);
  }
  lights.push_back(light_at_cell({0, g.dims.y / 2, g.dims.z - 1}, {3.0f, 0.0f, 1.0f}));
  lights.push_back(light_at_cell({2, 2, 2}, {1.0f, 1.0f, 0.0f}));
  lights.push_back(light_at_cell({2, 2, 2}, {0.5f, 2.0f, 0.25f}));
  Light outside;
  outside.position = glm::vec3(-3.0f, 1.0f, 1.0f);
  outside.color = glm::vec3(50.0f);
  lights.push_back(outside);
  return lights;
}

/// Largest |a - b| relative to the largest |b| (or 1 when everything is smaller).
inline double max_relative_difference(const std::vector<float>& a, const std::vector<float>& b) {
  double scale = 1.0;
  for (float v : b) scale = std::max(scale, static_cast<double>(std::fabs(v)));
  double worst = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double d = std::fabs(static_cast<double>(a[i]) - static_cast<double>(b[i]));
    if (std::isnan(d)) return INFINITY;
    worst = std::max(worst, d);
  }
  return worst / scale;
}

/// A device simulation and the C++ reference driven in lockstep: same grid, mask, parameters and lights,
/// both started; the tests then compare their light.
struct Lockstep {
  Simulation sim;
  ReferenceSimulation ref;
  Lockstep(Device& device, const GridSpec& grid, const std::vector<std::uint8_t>& mask, const SimulationParams& params,
           const std::vector<Light>& lights)
      : sim(device, grid, mask, params), ref(grid, mask, params) {
    set_lights(lights);
    sim.reset();
    ref.reset();
  }
  void set_lights(const std::vector<Light>& lights) {
    sim.set_lights(lights);
    ref.set_lights(lights);
  }
  void set_params(const SimulationParams& params) {
    sim.set_params(params);
    ref.set_params(params);
  }
  void step(int updates) {
    sim.step(updates);
    ref.step(updates);
  }
};

}  // namespace irvol::test
