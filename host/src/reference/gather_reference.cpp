// The gather volume's plain C++ references (docs/method.md section 12): kernels/gather.cl operation for operation
// (the same march, march.hpp; the same tables, gather_impl.hpp; the same sums in the same order; no FMA contraction
// on either side). Any change here must be made there too.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <glm/vec4.hpp>

#include "gather/gather_impl.hpp"
#include "irvol/error.hpp"
#include "irvol/gather.hpp"
#include "irvol/reference.hpp"
#include "surfaces/direct_light_impl.hpp"
#include "surfaces/march.hpp"
#include "surfaces/ray_frame.hpp"

namespace irvol {

namespace {

/// max(0, d) to the power kSurfaceRecordFacingPower, by repeated products (the kernel's order).
float facing_weight(float d) {
  const float w = std::max(d, 0.0f);
  float r = 1.0f;
  for (int k = 0; k < kSurfaceRecordFacingPower; ++k) r *= w;
  return r;
}

glm::vec3 cell_centre(const GridSpec& grid, std::int32_t c) {
  const int nx = grid.dims.x, ny = grid.dims.y;
  const int i = c % nx, j = (c / nx) % ny, k = c / (nx * ny);
  return glm::vec3(static_cast<float>(i) + 0.5f, static_cast<float>(j) + 0.5f, static_cast<float>(k) + 0.5f);
}

int lattice_low(int x, int stride) { return (x / stride) * stride; }
int lattice_high(int a0, int stride, int n) { return std::min(a0 + stride, n - 1); }
float lattice_fraction(int x, int a0, int a1) {
  return a1 > a0 ? static_cast<float>(x - a0) / static_cast<float>(a1 - a0) : 0.0f;
}

void check_rays(const GatherRays& rays, std::size_t surfaces, const char* what) {
  if (rays.surface_rays < 1 || rays.surface_hits.size() != surfaces * static_cast<std::size_t>(rays.surface_rays)) {
    throw UsageError(std::string(what) + ": the ray table does not match the " + std::to_string(surfaces) +
                     " surface cells");
  }
}

}  // namespace

GatherRays reference_gather_rays(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                 const SurfaceCells& surfaces, const GatherOptions& options) {
  options.validate();
  march::check_solid(grid, solid, "reference_gather_rays");
  march::check_surfaces(surfaces, "reference_gather_rays");
  GatherRays out;
  out.surface_rays = options.surface_rays;
  out.probe_rays = options.probe_rays;
  out.lattice_stride = options.lattice_stride;
  const march::Occluders occluders(grid, solid, surfaces, true);
  const std::vector<std::int32_t> surface_at = gather::surface_at_table(grid, solid, surfaces);
  const std::vector<glm::vec3> local = cosine_ray_directions(options.surface_rays);
  const std::vector<glm::vec3> sphere = sphere_ray_directions(options.probe_rays);
  const auto sr = static_cast<std::size_t>(options.surface_rays);
  const auto pr = static_cast<std::size_t>(options.probe_rays);
  out.surface_hits.assign(surfaces.size() * sr, -1);
  march::parallel_ranges(surfaces.size(), [&](std::size_t first, std::size_t last) {
    for (std::size_t s = first; s < last; ++s) {
      const surfaces::Frame f = surfaces::gather_ray_frame(grid, solid, surfaces, s);
      for (std::size_t r = 0; r < sr; ++r) {
        const glm::vec3 d = surfaces::frame_direction(f, local[r]);
        std::int64_t passed = -1;
        const std::int64_t hit =
            march::first_hit(grid.dims, occluders.map.data(), occluders.hit_planes, f.start, d, passed);
        out.surface_hits[s * sr + r] = gather::surface_taken_at_hit(surface_at.data(), surfaces, hit, passed, d);
      }
    }
  });
  out.surface_at.assign(surface_at.size(), -1);
  for (std::size_t c = 0; 2 * c < surface_at.size(); ++c) {
    const std::int32_t first = surface_at[2 * c], count = surface_at[2 * c + 1];
    if (count >= 1 && first >= 0) out.surface_at[2 * c] = first;
    if (count >= 2 && first >= 0) out.surface_at[2 * c + 1] = first + 1;
  }
  gather::ProbeLayout layout = gather::probe_layout(grid, solid, options.lattice_stride);
  out.probe_cells = std::move(layout.probe_cells);
  out.fill_cells = std::move(layout.fill_cells);
  out.probe_hits.assign(out.probe_cells.size() * pr, -1);
  march::parallel_ranges(out.probe_cells.size(), [&](std::size_t first, std::size_t last) {
    for (std::size_t p = first; p < last; ++p) {
      const glm::vec3 start = cell_centre(grid, out.probe_cells[p]);
      for (std::size_t r = 0; r < pr; ++r) {
        std::int64_t passed = -1;
        const std::int64_t hit =
            march::first_hit(grid.dims, occluders.map.data(), occluders.hit_planes, start, sphere[r], passed);
        out.probe_hits[p * pr + r] = gather::surface_taken_at_hit(surface_at.data(), surfaces, hit, passed, sphere[r]);
      }
    }
  });
  return out;
}

std::vector<glm::vec3> reference_gather(const GatherRays& rays, const std::vector<glm::vec3>& radiosity) {
  check_rays(rays, radiosity.size(), "reference_gather");
  const auto sr = static_cast<std::size_t>(rays.surface_rays);
  const float inv_rays = 1.0f / static_cast<float>(rays.surface_rays);
  std::vector<glm::vec3> out(radiosity.size());
  for (std::size_t s = 0; s < radiosity.size(); ++s) {
    glm::vec3 sum(0.0f);
    for (std::size_t r = 0; r < sr; ++r) {
      const std::int32_t h = rays.surface_hits[s * sr + r];
      if (h < 0) continue;
      const glm::vec3& b = radiosity[static_cast<std::size_t>(h)];
      sum = glm::vec3(sum.x + b.x, sum.y + b.y, sum.z + b.z);
    }
    out[s] = glm::vec3(sum.x * inv_rays, sum.y * inv_rays, sum.z * inv_rays);
  }
  return out;
}

std::vector<float> reference_surface_field(const GridSpec& grid, const GatherRays& rays,
                                           const std::vector<glm::vec3>& radiosity,
                                           const std::vector<glm::vec3>& incident,
                                           const std::vector<glm::vec3>& normals) {
  const std::size_t cells = grid.cell_count();
  if (rays.surface_at.size() != 2 * cells || incident.size() != radiosity.size() ||
      normals.size() != radiosity.size()) {
    throw UsageError("reference_surface_field: " + std::to_string(rays.surface_at.size()) + " slot-table entries, " +
                     std::to_string(radiosity.size()) + " radiosities, " + std::to_string(incident.size()) +
                     " incident lights and " + std::to_string(normals.size()) + " normals for a grid of " +
                     std::to_string(cells) + " cells");
  }
  const auto pr = static_cast<std::size_t>(rays.probe_rays);
  if (rays.probe_rays < 1 || rays.probe_hits.size() != rays.probe_cells.size() * pr) {
    throw UsageError("reference_surface_field: the probe ray table does not match its probes");
  }
  std::vector<float> field(cells * kGatherCoefficients, 0.0f);
  const std::vector<glm::vec3> dirs = sphere_ray_directions(rays.probe_rays);
  const float inv_rays = 1.0f / static_cast<float>(rays.probe_rays);
  const float two_inv_rays = 2.0f / static_cast<float>(rays.probe_rays);
  std::vector<std::int32_t> probe_of(cells, -1);
  for (std::size_t p = 0; p < rays.probe_cells.size(); ++p) {
    const auto c = static_cast<std::size_t>(rays.probe_cells[p]);
    probe_of[c] = static_cast<std::int32_t>(p);
    glm::vec3 s0(0.0f), sr(0.0f), sg(0.0f), sb(0.0f);
    for (std::size_t r = 0; r < pr; ++r) {
      const std::int32_t h = rays.probe_hits[p * pr + r];
      if (h < 0) continue;
      if (static_cast<std::size_t>(h) >= radiosity.size()) {
        throw UsageError("reference_surface_field: a ray meets surface cell " + std::to_string(h) + " of " +
                         std::to_string(radiosity.size()));
      }
      const glm::vec3& b = radiosity[static_cast<std::size_t>(h)];
      const glm::vec3& w = dirs[r];
      s0 = glm::vec3(s0.x + b.x, s0.y + b.y, s0.z + b.z);
      sr = glm::vec3(sr.x + b.x * w.x, sr.y + b.x * w.y, sr.z + b.x * w.z);
      sg = glm::vec3(sg.x + b.y * w.x, sg.y + b.y * w.y, sg.z + b.y * w.z);
      sb = glm::vec3(sb.x + b.z * w.x, sb.y + b.z * w.y, sb.z + b.z * w.z);
    }
    float* f = &field[c * kGatherCoefficients];
    const float values[12] = {s0.x * inv_rays, sr.x * two_inv_rays, sr.y * two_inv_rays, sr.z * two_inv_rays,
                              s0.y * inv_rays, sg.x * two_inv_rays, sg.y * two_inv_rays, sg.z * two_inv_rays,
                              s0.z * inv_rays, sb.x * two_inv_rays, sb.y * two_inv_rays, sb.z * two_inv_rays};
    std::copy(values, values + 12, f);
  }
  const int stride = rays.lattice_stride;
  const int nx = grid.dims.x, ny = grid.dims.y, nz = grid.dims.z;
  for (const std::int32_t c : rays.fill_cells) {
    const int i = c % nx, j = (c / nx) % ny, k = c / (nx * ny);
    const int x0 = lattice_low(i, stride), y0 = lattice_low(j, stride), z0 = lattice_low(k, stride);
    const int x1 = lattice_high(x0, stride, nx), y1 = lattice_high(y0, stride, ny), z1 = lattice_high(z0, stride, nz);
    const float tx = lattice_fraction(i, x0, x1), ty = lattice_fraction(j, y0, y1), tz = lattice_fraction(k, z0, z1);
    glm::vec4 v[3] = {glm::vec4(0.0f), glm::vec4(0.0f), glm::vec4(0.0f)};
    float weight = 0.0f;
    for (int dz = 0; dz < 2; ++dz) {
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          const int cx = dx ? x1 : x0, cy = dy ? y1 : y0, cz = dz ? z1 : z0;
          const std::size_t corner = grid.index(cx, cy, cz);
          if (probe_of[corner] < 0) continue;
          const float w = (dx ? tx : 1.0f - tx) * (dy ? ty : 1.0f - ty) * (dz ? tz : 1.0f - tz);
          if (!(w > 0.0f)) continue;
          const float* f = &field[corner * kGatherCoefficients];
          for (int ch = 0; ch < 3; ++ch) v[ch] += glm::vec4(f[4 * ch], f[4 * ch + 1], f[4 * ch + 2], f[4 * ch + 3]) * w;
          weight += w;
        }
      }
    }
    if (weight > 0.0f) {
      for (glm::vec4& x : v) x /= weight;
    }
    float* f = &field[static_cast<std::size_t>(c) * kGatherCoefficients];
    for (int ch = 0; ch < 3; ++ch) {
      for (int q = 0; q < 4; ++q) f[4 * ch + q] = v[ch][q];
    }
  }
  // The surface records: a cell named in the slot table is solid (open cells have no entry).
  for (std::size_t c = 0; c < cells; ++c) {
    float* f = &field[c * kGatherCoefficients];
    for (int side = 0; side < 2; ++side) {
      const std::int32_t s = rays.surface_at[2 * c + static_cast<std::size_t>(side)];
      if (s < 0) continue;
      if (static_cast<std::size_t>(s) >= incident.size()) {
        throw UsageError("reference_surface_field: the slot table names surface cell " + std::to_string(s) + " of " +
                         std::to_string(incident.size()));
      }
      const glm::vec3& i = incident[static_cast<std::size_t>(s)];
      const glm::vec3& m = normals[static_cast<std::size_t>(s)];
      for (int k = 0; k < 3; ++k) {
        f[3 * side + k] = i[k];
        f[(side == 0 ? kSurfaceRecordNormal0 : kSurfaceRecordNormal1) + k] = m[k];
      }
    }
  }
  return field;
}

std::vector<float> reference_light_field(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                         const SurfaceCells& surfaces, const std::vector<Light>& lights) {
  march::check_solid(grid, solid, "reference_light_field");
  march::check_surfaces(surfaces, "reference_light_field");
  const std::size_t cells = grid.cell_count();
  std::vector<float> field(cells * kGatherCoefficients, 0.0f);
  if (lights.empty()) return field;
  const DirectLightOptions options;
  const float infinity = std::numeric_limits<float>::infinity();
  std::vector<glm::vec3> ends(lights.size());
  std::vector<std::int64_t> end_cells(lights.size());
  for (std::size_t l = 0; l < lights.size(); ++l) {
    ends[l] = direct::ray_end(grid, lights[l], options);
    end_cells[l] = lights[l].type == LightType::Directional ? -1 : march::cell_index_of(grid.dims, ends[l]);
  }
  const march::Occluders occ(grid, solid, surfaces);
  const std::size_t chunk = static_cast<std::size_t>(direct::lights_per_chunk(grid.dims));
  march::parallel_ranges(cells, [&](std::size_t first, std::size_t last) {
    for (std::size_t c = first; c < last; ++c) {
      if (solid[c] != 0) continue;
      const glm::vec3 start = cell_centre(grid, static_cast<std::int32_t>(c));
      const glm::vec3 p = grid.grid_to_world_point(start);
      glm::vec4 total[3] = {glm::vec4(0.0f), glm::vec4(0.0f), glm::vec4(0.0f)};
      for (std::size_t c0 = 0; c0 < lights.size(); c0 += chunk) {
        glm::vec4 v[3] = {glm::vec4(0.0f), glm::vec4(0.0f), glm::vec4(0.0f)};
        const std::size_t c1 = std::min(lights.size(), c0 + chunk);
        for (std::size_t l = c0; l < c1; ++l) {
          const IncidentLight in = incident_light(lights[l], p);
          const glm::vec3& e = in.irradiance;
          if (e.x == 0.0f && e.y == 0.0f && e.z == 0.0f) continue;
          const bool is_directional = lights[l].type == LightType::Directional;
          const glm::vec3 dir = is_directional ? ends[l] : ends[l] - start;
          if (!march::visible(grid.dims, occ.map.data(), occ.planes, options.sub_cell_occluders, start, dir,
                              end_cells[l], is_directional ? infinity : 1.0f)) {
            continue;
          }
          const glm::vec3& w = in.to_light;
          const glm::vec3 q(e.x * 0.25f, e.y * 0.25f, e.z * 0.25f);
          const glm::vec3 h(e.x * 0.5f, e.y * 0.5f, e.z * 0.5f);
          for (int ch = 0; ch < 3; ++ch) {
            v[ch] = glm::vec4(v[ch].x + q[ch], v[ch].y + h[ch] * w.x, v[ch].z + h[ch] * w.y, v[ch].w + h[ch] * w.z);
          }
        }
        for (int ch = 0; ch < 3; ++ch) total[ch] = c0 == 0 ? v[ch] : total[ch] + v[ch];
      }
      float* f = &field[c * kGatherCoefficients];
      for (int ch = 0; ch < 3; ++ch) {
        for (int q = 0; q < 4; ++q) f[4 * ch + q] = total[ch][q];
      }
    }
  });
  return field;
}

std::vector<glm::vec3> reference_gather_lookup(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                               const std::vector<float>& field, const std::vector<glm::vec3>& points,
                                               const std::vector<glm::vec3>& normals, float offset_cells) {
  march::check_solid(grid, solid, "reference_gather_lookup");
  if (field.size() != grid.cell_count() * kGatherCoefficients) {
    throw UsageError("reference_gather_lookup: the field has " + std::to_string(field.size()) +
                     " values, the grid needs " + std::to_string(grid.cell_count() * kGatherCoefficients));
  }
  if (normals.size() != points.size()) {
    throw UsageError("reference_gather_lookup: " + std::to_string(points.size()) + " points but " +
                     std::to_string(normals.size()) + " normals");
  }
  const int nx = grid.dims.x, ny = grid.dims.y, nz = grid.dims.z;
  std::vector<glm::vec3> out(points.size());
  for (std::size_t q = 0; q < points.size(); ++q) {
    const glm::vec3 p = grid.world_to_grid(points[q]);
    const glm::vec3& n = normals[q];
    const glm::vec3 g(p.x + n.x * offset_cells, p.y + n.y * offset_cells, p.z + n.z * offset_cells);
    const glm::vec3 u(g.x - 0.5f, g.y - 0.5f, g.z - 0.5f);
    const glm::vec3 base(std::floor(u.x), std::floor(u.y), std::floor(u.z));
    const glm::vec3 t(u.x - base.x, u.y - base.y, u.z - base.z);
    const glm::ivec3 lower(static_cast<int>(base.x), static_cast<int>(base.y), static_cast<int>(base.z));
    // The surface records around p itself.
    const glm::vec3 us(p.x - 0.5f, p.y - 0.5f, p.z - 0.5f);
    const glm::vec3 us_base(std::floor(us.x), std::floor(us.y), std::floor(us.z));
    const glm::vec3 ts(us.x - us_base.x, us.y - us_base.y, us.z - us_base.z);
    const glm::ivec3 us_lower(static_cast<int>(us_base.x), static_cast<int>(us_base.y), static_cast<int>(us_base.z));
    glm::vec3 record_sum(0.0f);
    float record_weight = 0.0f;
    for (int dz = 0; dz < 2; ++dz) {
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          const int cx = std::clamp(us_lower.x + dx, 0, nx - 1);
          const int cy = std::clamp(us_lower.y + dy, 0, ny - 1);
          const int cz = std::clamp(us_lower.z + dz, 0, nz - 1);
          const std::size_t ci = grid.index(cx, cy, cz);
          if (solid[ci] == 0) continue;
          const float w = (dx ? ts.x : 1.0f - ts.x) * (dy ? ts.y : 1.0f - ts.y) * (dz ? ts.z : 1.0f - ts.z);
          const float* f = &field[ci * kGatherCoefficients];
          const float* m0 = f + kSurfaceRecordNormal0;
          const float* m1 = f + kSurfaceRecordNormal1;
          const float w0 = w * facing_weight(m0[0] * n.x + m0[1] * n.y + m0[2] * n.z);
          const float w1 = w * facing_weight(m1[0] * n.x + m1[1] * n.y + m1[2] * n.z);
          record_sum = glm::vec3(record_sum.x + (w0 * f[0] + w1 * f[3]), record_sum.y + (w0 * f[1] + w1 * f[4]),
                                 record_sum.z + (w0 * f[2] + w1 * f[5]));
          record_weight += w0 + w1;
        }
      }
    }
    glm::vec4 front_sum[3] = {glm::vec4(0.0f), glm::vec4(0.0f), glm::vec4(0.0f)};
    glm::vec4 open_sum[3] = {glm::vec4(0.0f), glm::vec4(0.0f), glm::vec4(0.0f)};
    float front = 0.0f, open = 0.0f;
    for (int dz = 0; dz < 2; ++dz) {
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          const int cx = std::clamp(lower.x + dx, 0, nx - 1);
          const int cy = std::clamp(lower.y + dy, 0, ny - 1);
          const int cz = std::clamp(lower.z + dz, 0, nz - 1);
          const std::size_t ci = grid.index(cx, cy, cz);
          if (solid[ci] != 0) continue;
          const float w = (dx ? t.x : 1.0f - t.x) * (dy ? t.y : 1.0f - t.y) * (dz ? t.z : 1.0f - t.z);
          const float* f = &field[ci * kGatherCoefficients];
          const float ahead = (static_cast<float>(cx) + 0.5f - p.x) * n.x +
                              (static_cast<float>(cy) + 0.5f - p.y) * n.y + (static_cast<float>(cz) + 0.5f - p.z) * n.z;
          for (int ch = 0; ch < 3; ++ch) {
            const glm::vec4 v = glm::vec4(f[4 * ch], f[4 * ch + 1], f[4 * ch + 2], f[4 * ch + 3]) * w;
            open_sum[ch] += v;
            if (ahead > 0.0f) front_sum[ch] += v;
          }
          open += w;
          if (ahead > 0.0f) front += w;
        }
      }
    }
    glm::vec3 e(0.0f);
    for (int ch = 0; ch < 3; ++ch) {
      glm::vec4 v(0.0f);
      if (front > 0.0f) {
        v = front_sum[ch] / front;
      } else if (open > 0.0f) {
        v = open_sum[ch] / open;
      }
      e[ch] = std::max(v.x + (v.y * n.x + v.z * n.y + v.w * n.z), 0.0f);
    }
    const float total = record_weight + kSurfaceRecordFieldWeight;
    for (int ch = 0; ch < 3; ++ch) e[ch] = (record_sum[ch] + kSurfaceRecordFieldWeight * e[ch]) / total;
    out[q] = e;
  }
  return out;
}

}  // namespace irvol
