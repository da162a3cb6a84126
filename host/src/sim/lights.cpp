#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "irvol/layout.hpp"
#include "irvol/simulation.hpp"

namespace irvol {

namespace {
std::string cell_text(const glm::ivec3& c) {
  std::ostringstream out;
  out << "(" << c.x << ", " << c.y << ", " << c.z << ")";
  return out.str();
}
}  // namespace

std::vector<LightPlacement> place_lights(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                         const std::vector<Light>& lights) {
  std::vector<LightPlacement> placements;
  for (std::size_t l = 0; l < lights.size(); ++l) {
    LightPlacement p;
    p.light = static_cast<int>(l);
    p.position = lights[l].position;
    p.color = lights[l].color;
    if (lights[l].type == LightType::Directional) {
      p.note = "directional light has no position; held sources cannot model it (use --sources surfaces)";
      placements.push_back(p);
      continue;
    }
    // A held source spreads its colour the same way in every direction: a spot's cone and an emitter's
    // cosine lobe are lost, which the placement says.
    const std::string shape_note =
        lights[l].type == LightType::Spot ? "spot light held like a point light: held sources do not model its cone"
        : lights[l].type == LightType::Emitter ? "emitter held like a point light: held sources do not model its lobe"
                                               : "";
    auto with_shape_note = [&shape_note](const std::string& note) {
      if (shape_note.empty()) return note;
      return note.empty() ? shape_note : note + "; " + shape_note;
    };
    const glm::vec3 g = grid.world_to_grid(p.position);
    if (!std::isfinite(g.x) || !std::isfinite(g.y) || !std::isfinite(g.z)) {
      p.note = "position is not finite; injects nothing";
      placements.push_back(p);
      continue;
    }
    // floor() of a float far outside the grid does not fit an int: test the range in float first.
    const glm::vec3 fl = glm::floor(g);
    if (fl.x < 0.0f || fl.y < 0.0f || fl.z < 0.0f || fl.x >= static_cast<float>(grid.dims.x) ||
        fl.y >= static_cast<float>(grid.dims.y) || fl.z >= static_cast<float>(grid.dims.z)) {
      p.note = "outside the grid; injects nothing";
      placements.push_back(p);
      continue;
    }
    const glm::ivec3 cell(static_cast<int>(fl.x), static_cast<int>(fl.y), static_cast<int>(fl.z));
    if (!solid[grid.index(cell.x, cell.y, cell.z)]) {
      p.cell = cell;
      p.injected = true;
      p.note = with_shape_note("");
      placements.push_back(p);
      continue;
    }
    // The light's cell is solid: take the non-solid neighbour whose centre is nearest to the light.
    bool found = false;
    float best_distance = 0.0f;
    std::size_t best_index = 0;
    glm::ivec3 best_cell{-1};
    for (const glm::ivec3& offset : neighbour_offsets()) {
      const glm::ivec3 q = cell + offset;
      if (!grid.inside(q.x, q.y, q.z)) continue;
      const std::size_t qi = grid.index(q.x, q.y, q.z);
      if (solid[qi]) continue;
      const glm::vec3 d = glm::vec3(q) + glm::vec3(0.5f) - g;
      const float distance = d.x * d.x + d.y * d.y + d.z * d.z;
      if (!found || distance < best_distance || (distance == best_distance && qi < best_index)) {
        found = true;
        best_distance = distance;
        best_index = qi;
        best_cell = q;
      }
    }
    if (found) {
      p.cell = best_cell;
      p.injected = true;
      p.note = with_shape_note("cell " + cell_text(cell) + " is solid; injected into its nearest non-solid neighbour " +
                               cell_text(best_cell));
    } else {
      p.note = "cell " + cell_text(cell) + " and all its neighbours are solid; injects nothing";
    }
    placements.push_back(p);
  }
  return placements;
}

Injection injection_from(const GridSpec& grid, const std::vector<LightPlacement>& placements) {
  struct CellLights {
    glm::vec3 color{0.0f};
    std::int32_t lowest_light = -1;
  };
  std::map<std::int32_t, CellLights> per_cell;
  for (const LightPlacement& p : placements) {
    if (!p.injected) continue;
    const auto index = static_cast<std::int32_t>(grid.index(p.cell.x, p.cell.y, p.cell.z));
    CellLights& cell = per_cell[index];
    cell.color += p.color;
    if (cell.lowest_light < 0 || p.light < cell.lowest_light) cell.lowest_light = p.light;
  }
  Injection injection;
  for (const auto& [cell, lights] : per_cell) {
    injection.cells.push_back(cell);
    injection.colors.push_back(lights.color);
    injection.lights.push_back(lights.lowest_light);
  }
  return injection;
}

std::vector<glm::ivec4> light_cells(const std::vector<LightPlacement>& placements) {
  std::vector<glm::ivec4> cells;
  for (const LightPlacement& p : placements) {
    cells.push_back(p.injected ? glm::ivec4(p.cell, 1) : glm::ivec4(0));
  }
  return cells;
}

}  // namespace irvol
