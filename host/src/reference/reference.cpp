#include "irvol/reference.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "irvol/error.hpp"

namespace irvol {

namespace {
constexpr std::uint8_t kFlagSolid = CellFlags::solid;
constexpr std::uint8_t kFlagCountMask = CellFlags::count_mask;

bool inside(const glm::ivec3& dims, const glm::ivec3& c) {
  return c.x >= 0 && c.y >= 0 && c.z >= 0 && c.x < dims.x && c.y < dims.y && c.z < dims.z;
}
std::size_t index_of(const glm::ivec3& dims, const glm::ivec3& c) {
  return static_cast<std::size_t>(c.x) +
         static_cast<std::size_t>(dims.x) *
             (static_cast<std::size_t>(c.y) + static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(c.z));
}
bool any_positive(const glm::vec3& v) { return v.x > 0.0f || v.y > 0.0f || v.z > 0.0f; }
/// The light a cell of `format` keeps of v.
glm::vec3 stored(const StorageFormat& format, const glm::vec3& v) {
  return {format.round(v.x), format.round(v.y), format.round(v.z)};
}
}  // namespace

void reference_diffuse(const SimulationParams& params, const glm::ivec3& dims, const std::vector<std::uint8_t>& flags,
                       const std::vector<glm::vec3>& a, std::vector<glm::vec3>& b,
                       const std::vector<float>* visibility) {
  const std::array<glm::ivec3, 26>& offsets = neighbour_offsets();
  b.assign(a.size(), glm::vec3(0.0f));
  const bool half = params.storage == Storage::Half;
  for (int k = 0; k < dims.z; ++k) {
    for (int j = 0; j < dims.y; ++j) {
      for (int i = 0; i < dims.x; ++i) {
        const glm::ivec3 c(i, j, k);
        glm::vec3 sum(0.0f);
        int lit = 0;
        for (int n = 0; n < params.neighbours; ++n) {
          const glm::ivec3 q = c + offsets[static_cast<std::size_t>(n)];
          if (!inside(dims, q)) continue;  // cells outside the grid do not exist
          const std::size_t qi = index_of(dims, q);
          if (flags[qi] & kFlagSolid) continue;
          sum.x = sum.x + a[qi].x;
          sum.y = sum.y + a[qi].y;
          sum.z = sum.z + a[qi].z;
          if (any_positive(a[qi])) ++lit;
        }
        const std::size_t ci = index_of(dims, c);
        const bool solid = (flags[ci] & kFlagSolid) != 0;
        const int count = flags[ci] & kFlagCountMask;
        float divisor = 0.0f;
        float factor = 1.0f;
        switch (params.kernel) {
          case KernelKind::Blur:  // divides by the full neighbourhood size, whatever the borders
            divisor = static_cast<float>(params.neighbours);
            break;
          case KernelKind::Contribution:
            divisor = static_cast<float>(count);
            factor = params.preservation;
            break;
          case KernelKind::Final:
            divisor = static_cast<float>(solid ? lit : count);
            factor = params.preservation;
            break;
        }
        glm::vec3 result(0.0f);
        if (divisor > 0.0f) {
          if (params.kernel == KernelKind::Blur) {
            result = glm::vec3(sum.x / divisor, sum.y / divisor, sum.z / divisor);
          } else {
            // S / divisor * f as S * (f / divisor): one division per cell, the rounding the kernels use.
            const float scale = factor / divisor;
            result = glm::vec3(sum.x * scale, sum.y * scale, sum.z * scale);
          }
        }
        if (visibility != nullptr) {
          const float v = (*visibility)[ci];
          if (v < params.visibility_threshold) result = glm::vec3(result.x * v, result.y * v, result.z * v);
        }
        // Half storage keeps the half nearest to each value; float storage the value itself.
        if (half) result = glm::vec3(round_to_half(result.x), round_to_half(result.y), round_to_half(result.z));
        b[ci] = result;
      }
    }
  }
}

void reference_visibility(const glm::ivec3& dims, const std::vector<std::uint8_t>& flags,
                          const std::vector<glm::ivec4>& light_cells, const std::vector<float>& visibility_a,
                          const std::vector<std::int32_t>& nearest_a, std::vector<float>& visibility_b,
                          std::vector<std::int32_t>& nearest_b) {
  const std::array<glm::ivec3, 26>& offsets = neighbour_offsets();
  visibility_b.assign(visibility_a.size(), 0.0f);
  nearest_b.assign(nearest_a.size(), -1);
  const auto light_count = static_cast<std::int32_t>(light_cells.size());
  for (int k = 0; k < dims.z; ++k) {
    for (int j = 0; j < dims.y; ++j) {
      for (int i = 0; i < dims.x; ++i) {
        const glm::ivec3 c(i, j, k);
        const std::size_t ci = index_of(dims, c);
        // Step 1: nearest light among near(c) and near(n) of the inside, non-solid face neighbours.
        std::int32_t best = -1;
        int best_distance = 0;
        const auto consider = [&](std::int32_t l) {
          if (l < 0 || l >= light_count || light_cells[static_cast<std::size_t>(l)].w == 0) return;
          const glm::ivec3 d = c - glm::ivec3(light_cells[static_cast<std::size_t>(l)]);
          const int distance = d.x * d.x + d.y * d.y + d.z * d.z;
          if (best < 0 || distance < best_distance || (distance == best_distance && l < best)) {
            best = l;
            best_distance = distance;
          }
        };
        consider(nearest_a[ci]);
        for (int n = 0; n < 6; ++n) {
          const glm::ivec3 q = c + offsets[static_cast<std::size_t>(n)];
          if (inside(dims, q) && !(flags[index_of(dims, q)] & kFlagSolid)) consider(nearest_a[index_of(dims, q)]);
        }
        nearest_b[ci] = best;
        // Step 2: visibility.
        float v = 0.0f;
        if (flags[ci] & kFlagSolid) {
          v = 0.0f;
        } else if (best < 0) {
          v = visibility_a[ci];
        } else {
          const glm::ivec3 d = c - glm::ivec3(light_cells[static_cast<std::size_t>(best)]);
          if (d == glm::ivec3(0)) {
            v = 1.0f;
          } else {
            const auto s = static_cast<float>(std::abs(d.x) + std::abs(d.y) + std::abs(d.z));
            for (int axis = 0; axis < 3; ++axis) {
              if (d[axis] == 0) continue;
              glm::ivec3 t = c;
              t[axis] -= d[axis] > 0 ? 1 : -1;  // one step towards the light
              const float towards = inside(dims, t) ? visibility_a[index_of(dims, t)] : 1.0f;
              v = v + (static_cast<float>(std::abs(d[axis])) / s) * towards;
            }
          }
        }
        visibility_b[ci] = v;
      }
    }
  }
}

float reference_max_abs_diff(const std::vector<glm::vec3>& a, const std::vector<glm::vec3>& b) {
  float m = 0.0f;
  for (std::size_t c = 0; c < a.size(); ++c) {
    for (int ch = 0; ch < 3; ++ch) {
      const float d = std::fabs(b[c][ch] - a[c][ch]);
      if (std::isnan(d)) return d;
      m = std::max(m, d);
    }
  }
  return m;
}

std::vector<std::uint8_t> reference_clearance(const glm::ivec3& dims, const std::vector<std::uint8_t>& solid,
                                              int largest) {
  const std::size_t count =
      static_cast<std::size_t>(dims.x) * static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(dims.z);
  if (solid.size() != count) throw UsageError("reference_clearance: the mask's size differs from the grid's");
  std::vector<std::uint8_t> out(count, static_cast<std::uint8_t>(largest));
  std::vector<std::size_t> frontier;
  for (std::size_t c = 0; c < count; ++c) {
    if (solid[c] != 0) {
      out[c] = 0;
      frontier.push_back(c);
    }
  }
  for (int d = 1; d < largest && !frontier.empty(); ++d) {
    std::vector<std::size_t> next;
    for (const std::size_t c : frontier) {
      const int i = static_cast<int>(c % static_cast<std::size_t>(dims.x));
      const int j = static_cast<int>((c / static_cast<std::size_t>(dims.x)) % static_cast<std::size_t>(dims.y));
      const int k = static_cast<int>(c / (static_cast<std::size_t>(dims.x) * static_cast<std::size_t>(dims.y)));
      for (int dk = -1; dk <= 1; ++dk) {
        for (int dj = -1; dj <= 1; ++dj) {
          for (int di = -1; di <= 1; ++di) {
            const int a = i + di, b = j + dj, e = k + dk;
            if (a < 0 || b < 0 || e < 0 || a >= dims.x || b >= dims.y || e >= dims.z) continue;
            const std::size_t n =
                static_cast<std::size_t>(a) +
                static_cast<std::size_t>(dims.x) *
                    (static_cast<std::size_t>(b) + static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(e));
            if (out[n] != largest) continue;  // solid, or reached at a smaller distance
            out[n] = static_cast<std::uint8_t>(d);
            next.push_back(n);
          }
        }
      }
    }
    frontier = std::move(next);
  }
  return out;
}

std::vector<glm::vec3> reference_lookup(const glm::ivec3& dims, const std::vector<std::uint8_t>& flags,
                                        const std::vector<glm::vec3>& light, const std::vector<glm::vec3>& grid_points,
                                        const std::vector<glm::vec3>& grid_normals, const LookupOptions& options) {
  std::vector<glm::vec3> out(grid_points.size());
  for (std::size_t p = 0; p < grid_points.size(); ++p) {
    glm::vec3 g = grid_points[p];
    if (options.normal_aware) {
      const glm::vec3 n = grid_normals[p];
      g = glm::vec3(g.x + n.x * options.normal_offset_cells, g.y + n.y * options.normal_offset_cells,
                    g.z + n.z * options.normal_offset_cells);
    }
    const glm::vec3 u = g - glm::vec3(0.5f);
    const glm::vec3 base(std::floor(u.x), std::floor(u.y), std::floor(u.z));
    const glm::vec3 t = u - base;
    const glm::ivec3 lower(base);
    glm::vec3 plain(0.0f), kept(0.0f);
    float kept_weight = 0.0f;
    for (int dz = 0; dz < 2; ++dz) {
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          const glm::ivec3 c(std::clamp(lower.x + dx, 0, dims.x - 1), std::clamp(lower.y + dy, 0, dims.y - 1),
                             std::clamp(lower.z + dz, 0, dims.z - 1));
          const float wx = dx ? t.x : 1.0f - t.x;
          const float wy = dy ? t.y : 1.0f - t.y;
          const float wz = dz ? t.z : 1.0f - t.z;
          const float w = wx * wy * wz;
          const std::size_t ci = index_of(dims, c);
          const glm::vec3 v = light[ci];
          plain = glm::vec3(plain.x + v.x * w, plain.y + v.y * w, plain.z + v.z * w);
          if (options.normal_aware && !(flags[ci] & kFlagSolid) && any_positive(v)) {
            kept = glm::vec3(kept.x + v.x * w, kept.y + v.y * w, kept.z + v.z * w);
            kept_weight = kept_weight + w;
          }
        }
      }
    }
    out[p] = (options.normal_aware && kept_weight > 0.0f)
                 ? glm::vec3(kept.x / kept_weight, kept.y / kept_weight, kept.z / kept_weight)
                 : plain;
  }
  return out;
}

ReferenceSimulation::ReferenceSimulation(const GridSpec& grid, std::vector<std::uint8_t> solid,
                                         const SimulationParams& params)
    : grid_(grid), solid_(std::move(solid)), params_(params) {
  params_.validate();
  if (solid_.size() != grid_.cell_count()) throw UsageError("solid mask size does not match the grid");
  flags_ = cell_flags(grid_.dims, solid_, params_.neighbours);
  reset();
}

void ReferenceSimulation::set_params(const SimulationParams& params) {
  params.validate();
  const bool visibility_starts = params.visibility && !params_.visibility;
  params_ = params;
  flags_ = cell_flags(grid_.dims, solid_, params_.neighbours);
  // What the new storage keeps of the light and V (rounding is idempotent, and the identity for float).
  const StorageFormat format = StorageFormat::of(params_.storage);
  for (glm::vec3& v : a_) v = stored(format, v);
  for (float& v : vis_a_) v = format.round(v);
  if (visibility_starts) reset_visibility();
}

void ReferenceSimulation::set_lights(const std::vector<Light>& lights) {
  placements_ = place_lights(grid_, solid_, lights);
  injection_ = injection_from(grid_, placements_);
  light_cells_ = irvol::light_cells(placements_);
}

void ReferenceSimulation::inject(std::vector<glm::vec3>& target, std::vector<float>& visibility,
                                 std::vector<std::int32_t>& nearest) const {
  const StorageFormat format = StorageFormat::of(params_.storage);
  for (std::size_t n = 0; n < injection_.cells.size(); ++n) {
    const glm::vec3 color = stored(format, injection_.colors[n]);
    const auto cell = static_cast<std::size_t>(injection_.cells[n]);
    target[cell] = color;
    if (params_.visibility) {
      visibility[cell] = 1.0f;
      nearest[cell] = injection_.lights[n];
    }
  }
}

void ReferenceSimulation::reset_visibility() {
  vis_a_.assign(grid_.cell_count(), 1.0f);
  for (std::size_t c = 0; c < solid_.size(); ++c) {
    if (solid_[c]) vis_a_[c] = 0.0f;
  }
  near_a_.assign(grid_.cell_count(), -1);
  vis_b_ = vis_a_;
  near_b_ = near_a_;
}

void ReferenceSimulation::reset() {
  a_.assign(grid_.cell_count(), glm::vec3(0.0f));
  b_.assign(grid_.cell_count(), glm::vec3(0.0f));
  reset_visibility();
  // Only the light is injected at the start; nearest lights start as none (docs/method.md section 5).
  for (std::size_t n = 0; n < injection_.cells.size(); ++n) {
    a_[static_cast<std::size_t>(injection_.cells[n])] =
        stored(StorageFormat::of(params_.storage), injection_.colors[n]);
  }
  updates_ = 0;
}

void ReferenceSimulation::step(int updates) {
  for (int u = 0; u < updates; ++u) step_measuring_change();
}

float ReferenceSimulation::step_measuring_change() {
  if (params_.visibility) {
    reference_visibility(grid_.dims, flags_, light_cells_, vis_a_, near_a_, vis_b_, near_b_);
    // The light is scaled by the V' the cell stores: half-rounded with half storage.
    const StorageFormat format = StorageFormat::of(params_.storage);
    for (float& v : vis_b_) v = format.round(v);
    reference_diffuse(params_, grid_.dims, flags_, a_, b_, &vis_b_);
  } else {
    reference_diffuse(params_, grid_.dims, flags_, a_, b_);
  }
  inject(b_, vis_b_, near_b_);
  const float change = reference_max_abs_diff(a_, b_);
  std::swap(a_, b_);
  std::swap(vis_a_, vis_b_);
  std::swap(near_a_, near_b_);
  ++updates_;
  return change;
}

std::vector<float> ReferenceSimulation::light_flat() const {
  std::vector<float> out;
  out.reserve(a_.size() * 3);
  for (const glm::vec3& v : a_) {
    out.push_back(v.x);
    out.push_back(v.y);
    out.push_back(v.z);
  }
  return out;
}

std::vector<glm::vec3> ReferenceSimulation::lookup(const std::vector<glm::vec3>& points,
                                                   const std::vector<glm::vec3>& normals,
                                                   const LookupOptions& options) const {
  std::vector<glm::vec3> gp, gn;
  world_to_grid_samples(grid_, points, normals, gp, gn);
  return reference_lookup(grid_.dims, flags_, a_, gp, gn, options);
}

}  // namespace irvol
