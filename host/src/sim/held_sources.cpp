#include "irvol/surface_sources.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

#include <glm/common.hpp>
#include <glm/geometric.hpp>

#include "cl/clock.hpp"
#include "irvol/error.hpp"
#include "surfaces/march.hpp"

namespace irvol {

std::string to_string(SourceModel model) { return model == SourceModel::Surfaces ? "surfaces" : "lights"; }

HeldCells held_cells_of(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces) {
  // The face offsets in docs/method.md section 3's order, the order of SurfaceCells::open_faces' bits.
  static const int kFaces[6][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
  struct Entry {
    std::int32_t cell;
    std::uint32_t surface;
  };
  std::vector<Entry> entries;
  const glm::ivec3& d = grid.dims;
  for (std::size_t s = 0; s < surfaces.size(); ++s) {
    const auto c = static_cast<std::size_t>(surfaces.cells[s]);
    const int i = static_cast<int>(c % static_cast<std::size_t>(d.x));
    const int j = static_cast<int>((c / static_cast<std::size_t>(d.x)) % static_cast<std::size_t>(d.y));
    const int k = static_cast<int>(c / (static_cast<std::size_t>(d.x) * static_cast<std::size_t>(d.y)));
    for (int f = 0; f < 6; ++f) {
      if (!(surfaces.open_faces[s] & (1u << f))) continue;
      // A one-sided surface reflects only towards its front: the open cells behind it (the far side of a wall
      // thinner than a cell, the padding under a floor) are not held at its radiosity.
      const glm::vec3 face(static_cast<float>(kFaces[f][0]), static_cast<float>(kFaces[f][1]),
                           static_cast<float>(kFaces[f][2]));
      if (!surfaces.double_sided[s] && !(glm::dot(face, surfaces.normal[s]) > 0.0f)) continue;
      const int a = i + kFaces[f][0], b = j + kFaces[f][1], e = k + kFaces[f][2];
      if (!grid.inside(a, b, e)) continue;
      const std::size_t o = grid.index(a, b, e);
      if (solid[o]) continue;
      entries.push_back({static_cast<std::int32_t>(o), static_cast<std::uint32_t>(s)});
    }
  }
  // The open cells of the grid's outermost layer that no surface holds are held at 0: outside the grid is a black
  // sky that absorbs what reaches it, as light leaving an open scene (the Cornell box's open front) is lost. Without
  // them the border would reflect (no neighbour outside is read) and keep that light in the volume.
  constexpr std::uint32_t kSky = 0xffffffffu;
  std::vector<std::int32_t> surface_held;
  surface_held.reserve(entries.size());
  for (const Entry& e : entries) surface_held.push_back(e.cell);
  std::sort(surface_held.begin(), surface_held.end());
  for (int k = 0; k < d.z; ++k) {
    for (int j = 0; j < d.y; ++j) {
      for (int i = 0; i < d.x; ++i) {
        const bool border = i == 0 || j == 0 || k == 0 || i == d.x - 1 || j == d.y - 1 || k == d.z - 1;
        if (!border) {
          i = d.x - 2;  // on to the row's last cell
          continue;
        }
        const std::size_t c = grid.index(i, j, k);
        if (solid[c]) continue;
        const auto cell = static_cast<std::int32_t>(c);
        if (!std::binary_search(surface_held.begin(), surface_held.end(), cell)) entries.push_back({cell, kSky});
      }
    }
  }
  std::sort(entries.begin(), entries.end(),
            [](const Entry& x, const Entry& y) { return x.cell != y.cell ? x.cell < y.cell : x.surface < y.surface; });
  HeldCells held;
  for (std::size_t n = 0; n < entries.size();) {
    std::size_t end = n;
    double total = 0.0;
    while (end < entries.size() && entries[end].cell == entries[n].cell) {
      if (entries[end].surface != kSky) total += surfaces.area[entries[end].surface];
      ++end;
    }
    held.cells.push_back(entries[n].cell);
    held.first.push_back(static_cast<std::uint32_t>(held.surface.size()));
    if (entries[n].surface == kSky) {  // a sky cell: no entries, held at 0
      n = end;
      continue;
    }
    for (std::size_t m = n; m < end; ++m) {
      held.surface.push_back(entries[m].surface);
      const double area = surfaces.area[entries[m].surface];
      held.weight.push_back(total > 0.0 ? static_cast<float>(area / total) : 1.0f / static_cast<float>(end - n));
    }
    n = end;
  }
  held.first.push_back(static_cast<std::uint32_t>(held.surface.size()));
  return held;
}

float default_preservation(SourceModel model) { return model == SourceModel::Surfaces ? 1.0f : 0.999f; }

Injection held_injection(const HeldCells& held, const std::vector<glm::vec3>& radiosity) {
  Injection injection;
  injection.cells = held.cells;
  injection.colors.resize(held.cells.size(), glm::vec3(0.0f));
  injection.lights.assign(held.cells.size(), -1);
  for (std::size_t h = 0; h < held.cells.size(); ++h) {
    glm::vec3 sum(0.0f);
    for (std::uint32_t e = held.first[h]; e < held.first[h + 1]; ++e)
      sum += held.weight[e] * radiosity[held.surface[e]];
    injection.colors[h] = sum;
  }
  return injection;
}

std::vector<std::int64_t> surface_cell_of_points(const GridSpec& grid, const SurfaceCells& surfaces,
                                                 const std::vector<glm::vec3>& points,
                                                 const std::vector<glm::vec3>& normals) {
  if (normals.size() != points.size()) throw UsageError("surface_cell_of_points: one normal per point needed");
  std::vector<std::int64_t> found(points.size(), -1);
  for (std::size_t p = 0; p < points.size(); ++p) {
    const glm::vec3 g = grid.world_to_grid(points[p]);
    if (!std::isfinite(g.x + g.y + g.z)) continue;
    const glm::ivec3 cell = glm::clamp(glm::ivec3(glm::floor(g)), glm::ivec3(0), grid.dims - 1);
    double best_distance = 0.0;
    float best_cos = -2.0f;
    std::int64_t near = -1, aligned = -1;
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const glm::ivec3 q = cell + glm::ivec3(dx, dy, dz);
          if (!grid.inside(q.x, q.y, q.z)) continue;
          const auto index = static_cast<std::int32_t>(grid.index(q.x, q.y, q.z));
          // A cell holds one surface cell, or two: the sides of a double-sided sheet.
          const auto range = std::equal_range(surfaces.cells.begin(), surfaces.cells.end(), index);
          for (auto it = range.first; it != range.second; ++it) {
            const auto s = static_cast<std::int64_t>(it - surfaces.cells.begin());
            const float cosine = glm::dot(surfaces.normal[static_cast<std::size_t>(s)], normals[p]);
            const glm::vec3 d = glm::vec3(q) + glm::vec3(0.5f) - g;
            const double distance = glm::dot(d, d);
            if (cosine > 0.70710678f && (near < 0 || distance < best_distance)) {
              near = s;
              best_distance = distance;
            }
            if (cosine > 0.0f && cosine > best_cos) {
              aligned = s;
              best_cos = cosine;
            }
          }
        }
      }
    }
    found[p] = near >= 0 ? near : aligned;
  }
  return found;
}

float default_reach_cells(const GridSpec& grid) {
  return static_cast<float>(std::max({grid.dims.x, grid.dims.y, grid.dims.z})) / 5.0f;
}

std::vector<glm::vec3> reach_points(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                    const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                    float reach_cells) {
  if (normals.size() != points.size()) throw UsageError("reach_points: one normal per point needed");
  if (solid.size() != grid.cell_count()) throw UsageError("reach_points: the solid mask does not fit the grid");
  if (!(reach_cells >= 0.0f) || !std::isfinite(reach_cells)) throw UsageError("reach_points: bad reach");
  std::vector<glm::vec3> out(points.size());
  const int steps = static_cast<int>(std::ceil(4.0f * reach_cells));  // free / 2 >= reach past 2 reach + 1.5
  for (std::size_t p = 0; p < points.size(); ++p) {
    const glm::vec3 g = grid.world_to_grid(points[p]);
    const glm::vec3& n = normals[p];
    float free = std::numeric_limits<float>::infinity();
    for (int step = 0; step <= steps; ++step) {
      const float s = 1.5f + 0.5f * static_cast<float>(step);
      const glm::vec3 q = glm::floor(g + n * s);
      const bool inside = q.x >= 0.0f && q.y >= 0.0f && q.z >= 0.0f && q.x < static_cast<float>(grid.dims.x) &&
                          q.y < static_cast<float>(grid.dims.y) && q.z < static_cast<float>(grid.dims.z);
      if (!inside || solid[grid.index(static_cast<int>(q.x), static_cast<int>(q.y), static_cast<int>(q.z))]) {
        free = s;
        break;
      }
    }
    const float offset = std::min(reach_cells, 0.5f * free);
    out[p] = grid.grid_to_world_point(g + n * offset);
  }
  return out;
}

struct SurfaceSources::State {
  State(Device d, const Scene& scene, const GridSpec& g, const std::vector<std::uint8_t>& mask)
      : device(d),
        grid(g),
        solid(mask),
        cells(find_surface_cells(scene, g, mask)),
        direct_light(std::move(d), g, mask, cells) {}
  Device device;
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  std::vector<std::uint8_t> occluder_changed;  // update_geometry's per-cell flags, all 0 between calls
  SurfaceCells cells;
  // The diffusion's held cells, made when first asked for (the gather does not use them).
  HeldCells held;
  bool held_valid = false;
  const HeldCells& held_cells() {
    if (!held_valid) {
      held = held_cells_of(grid, solid, cells);
      held_valid = true;
    }
    return held;
  }
  DirectLight direct_light;
  std::vector<glm::vec3> direct, indirect, radiosity;
  // The emitter lights of the last set_lights() and their direct light.
  std::vector<Light> emitters;
  std::vector<glm::vec3> emitter_direct;
  bool emitters_valid = false;
  // The punctual lights of the last set_lights() and their direct light.
  std::vector<Light> punctual;
  std::vector<glm::vec3> punctual_direct;
  // The surface cells' reach points for reach_of_points (0: none yet).
  std::vector<glm::vec3> reach;
  float reach_of_points = 0.0f;
  // The power balance: the volume holds balance x radiosity; enclosure per surface cell, once computed.
  glm::vec3 balance{1.0f};
  std::vector<float> enclosure;
  bool enclosure_valid = false;
  double direct_seconds = 0.0;
  std::size_t lights = 0;
  std::size_t affected = 0;  // surface cells whose direct light the last set_lights() or update computed
  /// direct = the emitters' + the punctual lights' (added in that order).
  void sum_direct() {
    direct = emitter_direct;
    if (!punctual.empty()) {
      for (std::size_t c = 0; c < cells.size(); ++c) direct[c] += punctual_direct[c];
    }
  }
  /// radiosity = albedo x (direct + indirect): the light the surfaces reflect.
  void reflect() {
    for (std::size_t c = 0; c < cells.size(); ++c) radiosity[c] = cells.albedo[c] * (direct[c] + indirect[c]);
  }
};

SurfaceSources::SurfaceSources(Device device, const Scene& scene, const GridSpec& grid,
                               const std::vector<std::uint8_t>& solid)
    : state_(std::make_unique<State>(std::move(device), scene, grid, solid)) {
  const std::size_t n = state_->cells.size();
  state_->direct.assign(n, glm::vec3(0.0f));
  state_->indirect.assign(n, glm::vec3(0.0f));
  state_->radiosity.assign(n, glm::vec3(0.0f));
}
SurfaceSources::~SurfaceSources() = default;
SurfaceSources::SurfaceSources(SurfaceSources&&) noexcept = default;
SurfaceSources& SurfaceSources::operator=(SurfaceSources&&) noexcept = default;

const SurfaceCells& SurfaceSources::cells() const { return state_->cells; }

const HeldCells& SurfaceSources::held() const { return state_->held_cells(); }

namespace {
bool same_lights(const std::vector<Light>& a, const std::vector<Light>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t l = 0; l < a.size(); ++l) {
    if (a[l].position != b[l].position || a[l].color != b[l].color || a[l].direction != b[l].direction ||
        a[l].type != b[l].type || a[l].range != b[l].range || a[l].inner_cone != b[l].inner_cone ||
        a[l].outer_cone != b[l].outer_cone) {
      return false;
    }
  }
  return true;
}
}  // namespace

void SurfaceSources::set_lights(const std::vector<Light>& lights, bool keep_indirect) {
  State& s = *state_;
  const auto started = std::chrono::steady_clock::now();
  std::vector<Light> punctual, emitters;
  for (const Light& l : lights) (l.type == LightType::Emitter ? emitters : punctual).push_back(l);
  if (!s.emitters_valid || !same_lights(emitters, s.emitters)) {
    s.emitters = emitters;
    s.emitter_direct =
        emitters.empty() ? std::vector<glm::vec3>(s.cells.size(), glm::vec3(0.0f)) : s.direct_light.compute(emitters);
    s.emitters_valid = true;
  }
  s.punctual = punctual;
  s.punctual_direct = punctual.empty() ? std::vector<glm::vec3>{} : s.direct_light.compute(punctual);
  s.sum_direct();
  // Wall clock, uploads and downloads included: some devices (rusticl) report no kernel times.
  s.direct_seconds = seconds_since(started);
  s.lights = lights.size();
  if (!keep_indirect) s.indirect.assign(s.cells.size(), glm::vec3(0.0f));
  s.reflect();
}

std::vector<glm::vec3> SurfaceSources::look_up_at_reach(const Simulation& simulation, float reach_cells) {
  State& s = *state_;
  const float reach = reach_cells > 0.0f ? reach_cells : default_reach_cells(s.grid);
  if (reach != s.reach_of_points) {
    s.reach = reach_points(s.grid, simulation.solid(), s.cells.position, s.cells.normal, reach);
    s.reach_of_points = reach;
  }
  LookupOptions lookup;
  lookup.normal_aware = true;
  lookup.normal_offset_cells = 0.0f;
  return simulation.lookup(s.reach, s.cells.normal, lookup);
}

namespace {

/// Whether the segment from a to b comes into the box [lo, hi] (slab test in double).
bool segment_meets_box(const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& lo, const glm::dvec3& hi) {
  double t_in = 0.0, t_out = 1.0;
  for (int axis = 0; axis < 3; ++axis) {
    const double d = b[axis] - a[axis];
    if (d == 0.0) {
      if (a[axis] < lo[axis] || a[axis] > hi[axis]) return false;
      continue;
    }
    double t0 = (lo[axis] - a[axis]) / d, t1 = (hi[axis] - a[axis]) / d;
    if (t0 > t1) std::swap(t0, t1);
    t_in = std::max(t_in, t0);
    t_out = std::min(t_out, t1);
    if (t_in > t_out) return false;
  }
  return true;
}

}  // namespace

void SurfaceSources::update_geometry(const std::vector<std::uint8_t>& solid, SurfaceCellsUpdate update,
                                     const std::vector<Light>& lights, const std::vector<CellBox>& region) {
  State& s = *state_;
  const auto started = std::chrono::steady_clock::now();
  const std::size_t n = update.cells.size();
  if (update.previous.size() != n) {
    throw UsageError("surface sources: the update's previous indices differ in length from its surface cells");
  }
  // Built before anything is replaced, so that a failure leaves the sources as they were.
  DirectLight direct_light(s.device, s.grid, solid, update.cells);
  std::vector<Light> punctual, emitters;
  for (const Light& l : lights) (l.type == LightType::Emitter ? emitters : punctual).push_back(l);

  // A surface cell keeps its direct light where it receives it as before (same position, normal, sidedness and ray
  // start) along rays that meet no cell whose occluder changed: a cell that turned solid or open, or a surface cell
  // (its plane) that is new, gone or moved; all of them lie in the region. Each changed cell is taken as a box per
  // brick of 8 around those of the brick, grown by a cell (the segments are tested in double to where the march
  // ends, DirectLight's ray ends; the march's rounding is far below a cell).
  // Per cell, kept between updates (a grid-sized allocation each frame costs more than the work): cleared again
  // below where it was set.
  std::vector<std::uint8_t>& occluder_changed = s.occluder_changed;
  occluder_changed.resize(s.grid.cell_count(), 0);
  std::vector<std::size_t> marked;
  const auto mark = [&](std::size_t c) {
    if (occluder_changed[c] == 0) marked.push_back(c);
    occluder_changed[c] = 1;
  };
  for (const CellBox& b : region) {
    for (int k = b.lo.z; k <= b.hi.z; ++k) {
      for (int j = b.lo.y; j <= b.hi.y; ++j) {
        for (int i = b.lo.x; i <= b.hi.x; ++i) {
          const std::size_t c = s.grid.index(i, j, k);
          if (solid[c] != s.solid[c]) mark(c);
        }
      }
    }
  }
  {
    std::vector<std::uint8_t> kept(s.cells.size(), 0);
    for (std::size_t c = 0; c < n; ++c) {
      const std::int32_t p = update.previous[c];
      const auto cell = static_cast<std::size_t>(update.cells.cells[c]);
      if (p < 0 || static_cast<std::size_t>(p) >= s.cells.size()) {
        mark(cell);
        continue;
      }
      const auto q = static_cast<std::size_t>(p);
      kept[q] = 1;
      if (s.cells.cells[q] != update.cells.cells[c] || s.cells.position[q] != update.cells.position[c] ||
          s.cells.normal[q] != update.cells.normal[c]) {
        mark(cell);
        mark(static_cast<std::size_t>(s.cells.cells[q]));
      }
    }
    for (std::size_t q = 0; q < s.cells.size(); ++q) {
      if (kept[q] == 0) mark(static_cast<std::size_t>(s.cells.cells[q]));
    }
  }
  const std::vector<CellBox> near = grown_and_merged(
      changed_boxes(s.grid.dims, 8, region, [&](std::size_t c) { return occluder_changed[c] != 0; }), 1, s.grid.dims);
  for (const std::size_t c : marked) occluder_changed[c] = 0;
  const double far = 2.0 * static_cast<double>(s.grid.dims.x + s.grid.dims.y + s.grid.dims.z);
  std::vector<glm::dvec3> ends;
  for (const Light& l : lights) {
    ends.push_back(glm::dvec3(l.type == LightType::Directional ? -glm::normalize(l.direction)
                                                               : direct::ray_end(s.grid, l, DirectLightOptions{})));
  }
  // The boxes' bounding spheres (a cell wider), for a cheaper first test: a segment whose line passes farther than
  // the radius from the centre, or that stays beyond it, misses the box.
  std::vector<glm::dvec4> spheres;
  for (const CellBox& b : near) {
    const glm::dvec3 lo(b.lo), hi(b.hi + glm::ivec3(1));
    spheres.emplace_back(0.5 * (lo + hi), 0.5 * glm::length(hi - lo) + 1.0);
  }
  // Per light and box, the cone of the box's sphere seen from the light: a surface cell outside it, or nearer the
  // light than the sphere begins, sends that light's segment past the box (a hundredth more in the cosine for
  // rounding); directional lights and lights inside a sphere take the exact test alone.
  struct Cone {
    glm::vec3 axis{0.0f};
    float cos_half = -2.0f;  // below -1: every cell is a candidate
    float nearest = 0.0f;
  };
  std::vector<Cone> cones(lights.size() * near.size());
  for (std::size_t l = 0; l < lights.size(); ++l) {
    if (lights[l].type == LightType::Directional) continue;
    for (std::size_t k = 0; k < near.size(); ++k) {
      const glm::dvec3 to_centre = glm::dvec3(spheres[k]) - ends[l];
      const double distance = glm::length(to_centre);
      const double radius = spheres[k].w;
      if (distance <= radius) continue;
      Cone& c = cones[l * near.size() + k];
      c.axis = glm::vec3(to_centre / distance);
      c.cos_half = static_cast<float>(std::sqrt(1.0 - (radius / distance) * (radius / distance))) - 0.01f;
      c.nearest = static_cast<float>(distance - radius) - 0.01f;
    }
  }
  const auto outside_cone = [&](std::size_t l, std::size_t k, const glm::dvec3& start) {
    const Cone& c = cones[l * near.size() + k];
    if (c.cos_half < -1.0f) return false;
    const glm::vec3 w = glm::vec3(start - ends[l]);
    const float length = glm::length(w);
    return length < c.nearest || glm::dot(w, c.axis) < c.cos_half * length;
  };
  const auto segment_meets = [&](std::size_t l, const glm::dvec3& a, const glm::dvec3& e) {
    for (std::size_t k = 0; k < near.size(); ++k) {
      if (outside_cone(l, k, a)) continue;
      const glm::dvec3 centre(spheres[k]);
      const glm::dvec3 d = e - a;
      const double dd = glm::dot(d, d);
      const double t = dd > 0.0 ? std::clamp(glm::dot(centre - a, d) / dd, 0.0, 1.0) : 0.0;
      const glm::dvec3 closest = a + t * d - centre;
      if (glm::dot(closest, closest) > spheres[k].w * spheres[k].w) continue;
      const CellBox& b = near[k];
      if (segment_meets_box(a, e, glm::dvec3(b.lo), glm::dvec3(b.hi + glm::ivec3(1)))) return true;
    }
    return false;
  };
  // The surface cells by brick of kBrick^3 cells, with the sphere around their ray starts: a brick whose sphere lies
  // outside every box's cone of a light, or wholly nearer the light than the cone begins, sends all its segments
  // towards that light past the boxes, and its cells skip the tests for it.
  constexpr int kBrick = 8;
  const double kCosSpare = std::cos(0.01), kSinSpare = std::sin(0.01);
  const glm::ivec3 bricks3 = (s.grid.dims + glm::ivec3(kBrick - 1)) / kBrick;
  const std::size_t groups = static_cast<std::size_t>(bricks3.x) * bricks3.y * bricks3.z;
  std::vector<std::uint32_t> group_of(n);
  std::vector<std::uint32_t> group_start(groups + 1, 0);
  for (std::size_t c = 0; c < n; ++c) {
    const auto cell = static_cast<std::size_t>(update.cells.cells[c]);
    const int i = static_cast<int>(cell % static_cast<std::size_t>(s.grid.dims.x));
    const int j =
        static_cast<int>((cell / static_cast<std::size_t>(s.grid.dims.x)) % static_cast<std::size_t>(s.grid.dims.y));
    const int k =
        static_cast<int>(cell / (static_cast<std::size_t>(s.grid.dims.x) * static_cast<std::size_t>(s.grid.dims.y)));
    group_of[c] = static_cast<std::uint32_t>(i / kBrick + bricks3.x * (j / kBrick + bricks3.y * (k / kBrick)));
    ++group_start[group_of[c] + 1];
  }
  for (std::size_t g = 0; g < groups; ++g) group_start[g + 1] += group_start[g];
  std::vector<std::uint32_t> members(n);
  {
    std::vector<std::uint32_t> next(group_start.begin(), group_start.end() - 1);
    for (std::size_t c = 0; c < n; ++c) members[next[group_of[c]]++] = static_cast<std::uint32_t>(c);
  }
  std::vector<std::uint8_t> group_clear(groups * lights.size(), 0);
  std::vector<std::uint8_t> group_all_clear(groups, 1);  // every light's segments pass the boxes
  march::parallel_ranges(groups, [&](std::size_t first, std::size_t last) {
    for (std::size_t g = first; g < last; ++g) {
      if (group_start[g] == group_start[g + 1]) continue;
      glm::dvec3 lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
      for (std::uint32_t m = group_start[g]; m < group_start[g + 1]; ++m) {
        const glm::dvec3 a(direct_light.ray_start(members[m]));
        lo = glm::min(lo, a);
        hi = glm::max(hi, a);
      }
      const glm::dvec3 centre = 0.5 * (lo + hi);
      const double radius = 0.5 * glm::length(hi - lo) + 1e-3;
      for (std::size_t l = 0; l < lights.size(); ++l) {
        bool clear = true;
        for (std::size_t k = 0; k < near.size() && clear; ++k) {
          const Cone& cone = cones[l * near.size() + k];
          if (cone.cos_half < -1.0f) {
            clear = false;
            break;
          }
          const glm::dvec3 w = centre - ends[l];
          const double length = glm::length(w);
          if (length + radius < static_cast<double>(cone.nearest)) continue;  // every start nearer than the cone begins
          if (length <= radius) {
            clear = false;
            break;
          }
          // Outside the cone by more than the sphere's angular radius a, a hundredth of a radian to spare: the angle
          // to the axis above h + a + 0.01 (h the cone's half-angle), compared by cosines (the sum below pi: its
          // sine positive).
          const double cos_h = std::clamp(static_cast<double>(cone.cos_half), -1.0, 1.0);
          const double sin_h = std::sqrt(1.0 - cos_h * cos_h);
          const double sin_a = std::min(1.0, radius / length);
          const double cos_a = std::sqrt(1.0 - sin_a * sin_a);
          const double cos_ae = cos_a * kCosSpare - sin_a * kSinSpare, sin_ae = sin_a * kCosSpare + cos_a * kSinSpare;
          const double cos_sum = cos_h * cos_ae - sin_h * sin_ae, sin_sum = sin_h * cos_ae + cos_h * sin_ae;
          clear = sin_sum > 0.0 && glm::dot(w, glm::dvec3(cone.axis)) < cos_sum * length;
        }
        group_clear[g * lights.size() + l] = clear ? 1 : 0;
        if (!clear) group_all_clear[g] = 0;
      }
    }
  });
  std::vector<std::int32_t> from(n, -1);
  std::vector<std::uint8_t> lit_again(n, 0);
  march::parallel_ranges(n, [&](std::size_t first, std::size_t last) {
    for (std::size_t c = first; c < last; ++c) {
      const std::int32_t p = update.previous[c];
      bool keeps = p >= 0 && static_cast<std::size_t>(p) < s.cells.size() &&
                   direct_light.same_cell(c, s.direct_light, static_cast<std::size_t>(p));
      const glm::dvec3 start(direct_light.ray_start(c));
      const std::uint8_t* clear = &group_clear[static_cast<std::size_t>(group_of[c]) * lights.size()];
      for (std::size_t l = 0; l < lights.size() && keeps && group_all_clear[group_of[c]] == 0; ++l) {
        if (clear[l] != 0) continue;
        keeps = !segment_meets(l, start, lights[l].type == LightType::Directional ? start + far * ends[l] : ends[l]);
      }
      if (keeps) {
        from[c] = p;
      } else {
        lit_again[c] = 1;
      }
    }
  });
  std::vector<std::uint32_t> affected;
  for (std::size_t c = 0; c < n; ++c) {
    if (lit_again[c] != 0) affected.push_back(static_cast<std::uint32_t>(c));
  }
  // Each part carried over where it may be, computed again where it must be.
  const auto part = [&](const std::vector<Light>& part_lights, bool same, const std::vector<glm::vec3>& before) {
    if (part_lights.empty()) return std::vector<glm::vec3>(n, glm::vec3(0.0f));
    if (!same) return direct_light.compute(part_lights);
    std::vector<glm::vec3> out(n, glm::vec3(0.0f));
    for (std::size_t c = 0; c < n; ++c) {
      if (from[c] >= 0) out[c] = before[static_cast<std::size_t>(from[c])];
    }
    const std::vector<glm::vec3> computed = direct_light.compute_at(part_lights, affected);
    for (std::size_t k = 0; k < affected.size(); ++k) out[affected[k]] = computed[k];
    return out;
  };
  std::vector<glm::vec3> emitter_direct =
      part(emitters, s.emitters_valid && same_lights(emitters, s.emitters), s.emitter_direct);
  std::vector<glm::vec3> punctual_direct =
      punctual.empty() ? std::vector<glm::vec3>{}
                       : part(punctual, same_lights(punctual, s.punctual) && s.punctual_direct.size() == s.cells.size(),
                              s.punctual_direct);

  std::vector<glm::vec3> indirect(n, glm::vec3(0.0f));
  for (std::size_t c = 0; c < n; ++c) {
    const std::int32_t p = update.previous[c];
    if (p >= 0 && static_cast<std::size_t>(p) < s.indirect.size())
      indirect[c] = s.indirect[static_cast<std::size_t>(p)];
  }
  s.direct_light = std::move(direct_light);
  s.cells = std::move(update.cells);
  s.solid = solid;
  s.held_valid = false;
  s.emitters = emitters;
  s.emitter_direct = std::move(emitter_direct);
  s.emitters_valid = true;
  s.punctual = punctual;
  s.punctual_direct = std::move(punctual_direct);
  s.reach.clear();
  s.reach_of_points = 0.0f;
  s.enclosure.clear();
  s.enclosure_valid = false;
  s.indirect = std::move(indirect);
  s.lights = lights.size();
  s.affected = affected.size();
  s.sum_direct();
  s.radiosity.assign(n, glm::vec3(0.0f));
  s.reflect();
  s.direct_seconds = seconds_since(started);
}

std::size_t SurfaceSources::last_direct_cells() const { return state_->affected; }

void SurfaceSources::gather(const Simulation& simulation, float reach_cells) {
  State& s = *state_;
  s.indirect = look_up_at_reach(simulation, reach_cells);
  s.reflect();
}

glm::vec3 SurfaceSources::rebalance(Simulation& simulation, float reach_cells, bool feed_back) {
  State& s = *state_;
  if (!s.enclosure_valid) {
    s.enclosure = enclosed_share(s.grid, simulation.solid(), s.cells);
    s.enclosure_valid = true;
  }
  std::vector<glm::vec3> looked_up = look_up_at_reach(simulation, reach_cells);
  glm::dvec3 received(0.0), sent(0.0);
  for (std::size_t c = 0; c < s.cells.size(); ++c) {
    const double area = s.cells.area[c];
    received += area * glm::dvec3(looked_up[c]);
    sent += area * static_cast<double>(s.enclosure[c]) * glm::dvec3(s.radiosity[c]);
  }
  glm::vec3 change(1.0f);
  for (int ch = 0; ch < 3; ++ch) {
    if (received[ch] > 0.0 && sent[ch] > 0.0 && std::isfinite(sent[ch] / received[ch])) {
      change[ch] = static_cast<float>(sent[ch] / received[ch]);
    }
  }
  if (change != glm::vec3(1.0f)) {
    std::vector<float> light = simulation.download_light();
    for (std::size_t i = 0; i < light.size(); ++i) light[i] *= change[static_cast<int>(i % 3)];
    simulation.set_light(light);
    for (glm::vec3& v : looked_up) v *= change;
  }
  s.balance *= change;
  s.indirect = std::move(looked_up);
  if (feed_back) s.reflect();
  hold_in(simulation);
  return change;
}

glm::vec3 SurfaceSources::balance() const { return state_->balance; }

const std::vector<float>& SurfaceSources::enclosure() const { return state_->enclosure; }

void SurfaceSources::hold_in(Simulation& simulation) const {
  State& s = *state_;
  std::vector<glm::vec3> held(s.radiosity.size());
  for (std::size_t c = 0; c < held.size(); ++c) held[c] = s.balance * s.radiosity[c];
  simulation.set_held_cells(held_injection(s.held_cells(), held));
}

const std::vector<glm::vec3>& SurfaceSources::direct() const { return state_->direct; }
const std::vector<glm::vec3>& SurfaceSources::indirect() const { return state_->indirect; }
const std::vector<glm::vec3>& SurfaceSources::radiosity() const { return state_->radiosity; }

namespace {
double power_of(const std::vector<glm::vec3>& per_area, const std::vector<glm::vec3>* factor,
                const std::vector<float>& area) {
  double sum = 0.0;
  for (std::size_t c = 0; c < per_area.size(); ++c) {
    const glm::vec3 v = factor ? (*factor)[c] * per_area[c] : per_area[c];
    sum += (static_cast<double>(v.x) + v.y + v.z) * area[c];
  }
  return sum;
}
}  // namespace

double SurfaceSources::first_bounce_power() const {
  return power_of(state_->direct, &state_->cells.albedo, state_->cells.area);
}
double SurfaceSources::reflected_power() const { return power_of(state_->radiosity, nullptr, state_->cells.area); }
double SurfaceSources::direct_seconds() const { return state_->direct_seconds; }
std::size_t SurfaceSources::light_count() const { return state_->lights; }

BounceReport run_bounces(Simulation& simulation, SurfaceSources& sources, const BounceOptions& options, float tolerance,
                         int max_updates) {
  if (options.bounces < 0) throw UsageError("bounces must be 0 (all) or more");
  if (options.gather_interval < 1) throw UsageError("the gather interval must be at least one update");
  BounceReport report;
  report.reflected_power.push_back(sources.reflected_power());
  // The balance needs a settled volume: only with a tolerance to settle it to.
  const bool balance = options.balance && tolerance > 0.0f;
  const auto balanced = [&](const glm::vec3& change) {
    ++report.rebalances;
    const float off = std::max({std::fabs(change.x - 1.0f), std::fabs(change.y - 1.0f), std::fabs(change.z - 1.0f)});
    report.balanced = off <= options.balance_tolerance;
    return report.balanced;
  };
  if (options.bounces > 0) {
    report.converged = true;
    for (int b = 1; b <= options.bounces; ++b) {
      sources.hold_in(simulation);
      if (tolerance > 0.0f) {
        report.last = simulation.run_until_converged(tolerance, max_updates);
      } else {
        simulation.step(max_updates);
        report.last = ConvergenceReport{max_updates, 0.0f, false};
      }
      report.updates += report.last.updates;
      report.converged = report.converged && (tolerance <= 0.0f || report.last.converged);
      report.bounces = b;
      if (b == options.bounces) {
        if (balance) balanced(sources.rebalance(simulation, options.reach_cells, false));
        break;
      }
      if (balance) {
        balanced(sources.rebalance(simulation, options.reach_cells, true));
      } else {
        sources.gather(simulation, options.reach_cells);
      }
      ++report.gathers;
      report.reflected_power.push_back(sources.reflected_power());
    }
    report.balance = sources.balance();
    return report;
  }
  sources.hold_in(simulation);
  while (report.updates < max_updates) {
    const int run = std::min(options.gather_interval, max_updates - report.updates);
    if (run > 1) simulation.step(run - 1);
    report.last.last_change = simulation.step_measuring_change();
    report.last.updates = report.updates += run;
    report.last.converged = tolerance > 0.0f && report.last.last_change < tolerance;
    const double before = sources.reflected_power();
    sources.gather(simulation, options.reach_cells);
    ++report.gathers;
    const double after = sources.reflected_power();
    report.reflected_power.push_back(after);
    sources.hold_in(simulation);
    if (report.last.converged && std::abs(after - before) <= options.power_tolerance * std::abs(after)) {
      // Settled on the current balance: balance it, and go on where that changed it.
      if (balance && !balanced(sources.rebalance(simulation, options.reach_cells, true))) {
        report.reflected_power.push_back(sources.reflected_power());
        continue;
      }
      report.converged = true;
      break;
    }
  }
  report.balance = sources.balance();
  return report;
}

}  // namespace irvol
