// The directional volume's plain C++ references (docs/method.md section 12): kernels/directional.cl operation for
// operation (the same march, march.hpp; the same sums in the same order; no FMA contraction on either side).
// Any change here must be made there too.
#include "irvol/directional.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/vec4.hpp>

#include "irvol/error.hpp"
#include "surfaces/direct_light_impl.hpp"
#include "surfaces/directional_impl.hpp"
#include "surfaces/march.hpp"

namespace irvol {

std::string directional_basis_description() {
  return "per cell and channel (R, G, B) four coefficients (c0, c1x, c1y, c1z): the irradiance of a surface with "
         "unit world-space normal n is max(0, c0 + c1 . n), spherical harmonics bands 0 and 1 of the irradiance; "
         "c0 is the irradiance averaged over all normal directions";
}

void DirectionalOptions::validate() const {
  if (surface_rays < 1 || surface_rays > 4096) {
    throw UsageError("directional: surface rays " + std::to_string(surface_rays) + ": expected 1 to 4096");
  }
  if (probe_rays < 1 || probe_rays > 4096) {
    throw UsageError("directional: probe rays " + std::to_string(probe_rays) + ": expected 1 to 4096");
  }
  if (lattice_stride < 2 || lattice_stride > 64) {
    throw UsageError("directional: lattice stride " + std::to_string(lattice_stride) + ": expected 2 to 64");
  }
}

std::vector<glm::vec3> cosine_ray_directions(int rays) {
  if (rays < 1) throw UsageError("cosine_ray_directions: at least one ray");
  std::vector<glm::vec3> local(static_cast<std::size_t>(rays));
  const double golden_angle = 3.14159265358979323846 * (3.0 - std::sqrt(5.0));
  for (int r = 0; r < rays; ++r) {
    const double radius = std::sqrt((r + 0.5) / rays);
    const double phi = golden_angle * r;
    local[static_cast<std::size_t>(r)] =
        glm::vec3(static_cast<float>(radius * std::cos(phi)), static_cast<float>(radius * std::sin(phi)),
                  static_cast<float>(std::sqrt(std::max(0.0, 1.0 - radius * radius))));
  }
  return local;
}

std::vector<glm::vec3> sphere_ray_directions(int rays) {
  if (rays < 1) throw UsageError("sphere_ray_directions: at least one ray");
  std::vector<glm::vec3> dirs(static_cast<std::size_t>(rays));
  const double golden_angle = 3.14159265358979323846 * (3.0 - std::sqrt(5.0));
  for (int r = 0; r < rays; ++r) {
    const double z = 1.0 - 2.0 * (r + 0.5) / rays;
    const double radius = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden_angle * r;
    glm::dvec3 d(radius * std::cos(phi), radius * std::sin(phi), z);
    d /= std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    dirs[static_cast<std::size_t>(r)] = glm::vec3(d);
  }
  return dirs;
}

namespace directional {

std::vector<std::int32_t> surface_at_table(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                           const SurfaceCells& surfaces) {
  const std::size_t cells = grid.cell_count();
  std::vector<std::int32_t> table(2 * cells, 0);
  for (std::size_t c = 0; c < cells; ++c) table[2 * c] = -1;
  for (std::size_t s = 0; s < surfaces.size(); ++s) {
    const auto cell = static_cast<std::size_t>(surfaces.cells[s]);
    if (cell >= cells) continue;
    if (table[2 * cell + 1] == 0) table[2 * cell] = static_cast<std::int32_t>(s);
    ++table[2 * cell + 1];
  }
  const glm::ivec3 d = grid.dims;
  constexpr int kFace[6][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
  std::vector<std::int32_t> borrowed;  // (cell, first, count), applied after the scan so borrowing never chains
  for (int k = 0; k < d.z; ++k) {
    for (int j = 0; j < d.y; ++j) {
      for (int i = 0; i < d.x; ++i) {
        const std::size_t c = grid.index(i, j, k);
        if (solid[c] == 0 || table[2 * c + 1] != 0) continue;
        bool open_face = false;
        for (const auto& f : kFace) {
          const int a = i + f[0], b = j + f[1], e = k + f[2];
          if (grid.inside(a, b, e) && solid[grid.index(a, b, e)] == 0) open_face = true;
        }
        if (!open_face) continue;
        int best_distance = std::numeric_limits<int>::max();
        std::size_t best = cells;
        for (int dz = -1; dz <= 1; ++dz) {
          for (int dy = -1; dy <= 1; ++dy) {
            for (int dx = -1; dx <= 1; ++dx) {
              const int a = i + dx, b = j + dy, e = k + dz;
              if (!grid.inside(a, b, e)) continue;
              const std::size_t n = grid.index(a, b, e);
              if (table[2 * n + 1] == 0 || table[2 * n] < 0) continue;
              const int distance = dx * dx + dy * dy + dz * dz;
              if (distance < best_distance || (distance == best_distance && n < best)) {
                best_distance = distance;
                best = n;
              }
            }
          }
        }
        if (best == cells) continue;
        borrowed.push_back(static_cast<std::int32_t>(c));
        borrowed.push_back(table[2 * best]);
        borrowed.push_back(table[2 * best + 1]);
      }
    }
  }
  for (std::size_t b = 0; b < borrowed.size(); b += 3) {
    const auto c = static_cast<std::size_t>(borrowed[b]);
    table[2 * c] = borrowed[b + 1];
    table[2 * c + 1] = borrowed[b + 2];
  }
  return table;
}

Frame ray_frame(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
                std::size_t s) {
  DirectLightOptions options;
  options.sub_cell_occluders = false;
  Frame f;
  f.start = direct::ray_start(grid, solid, surfaces, s, options);
  f.n = surfaces.normal[s];
  const glm::vec3 helper = std::fabs(f.n.x) < 0.9f ? glm::vec3(1.0f, 0.0f, 0.0f) : glm::vec3(0.0f, 1.0f, 0.0f);
  f.t1 = glm::normalize(glm::cross(f.n, helper));
  f.t2 = glm::cross(f.n, f.t1);
  return f;
}

ProbeLayout probe_layout(const GridSpec& grid, const std::vector<std::uint8_t>& solid, int lattice_stride) {
  ProbeLayout layout;
  const glm::ivec3 d = grid.dims;
  layout.probe_of.assign(grid.cell_count(), -1);
  for (int k = 0; k < d.z; ++k) {
    for (int j = 0; j < d.y; ++j) {
      for (int i = 0; i < d.x; ++i) {
        const std::size_t c = grid.index(i, j, k);
        if (solid[c] != 0) continue;
        bool probe = i % lattice_stride == 0 && j % lattice_stride == 0 && k % lattice_stride == 0;
        for (int dz = -1; dz <= 1 && !probe; ++dz) {
          for (int dy = -1; dy <= 1 && !probe; ++dy) {
            for (int dx = -1; dx <= 1 && !probe; ++dx) {
              const int a = i + dx, b = j + dy, e = k + dz;
              if (!grid.inside(a, b, e) || solid[grid.index(a, b, e)] != 0) probe = true;
            }
          }
        }
        if (probe) {
          layout.probe_of[c] = static_cast<std::int32_t>(layout.probe_cells.size());
          layout.probe_cells.push_back(static_cast<std::int32_t>(c));
        } else {
          layout.fill_cells.push_back(static_cast<std::int32_t>(c));
        }
      }
    }
  }
  return layout;
}

}  // namespace directional

namespace {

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

void check_rays(const DirectionalRays& rays, std::size_t surfaces, const char* what) {
  if (rays.surface_rays < 1 || rays.surface_hits.size() != surfaces * static_cast<std::size_t>(rays.surface_rays)) {
    throw UsageError(std::string(what) + ": the ray table does not match the " + std::to_string(surfaces) +
                     " surface cells");
  }
}

}  // namespace

DirectionalRays reference_directional_rays(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                           const SurfaceCells& surfaces, const DirectionalOptions& options) {
  options.validate();
  march::check_solid(grid, solid, "reference_directional_rays");
  march::check_surfaces(surfaces, "reference_directional_rays");
  DirectionalRays out;
  out.surface_rays = options.surface_rays;
  out.probe_rays = options.probe_rays;
  out.lattice_stride = options.lattice_stride;
  const std::vector<std::int32_t> occluders = direct::occluder_map(grid, solid, surfaces);
  const std::vector<std::int32_t> surface_at = directional::surface_at_table(grid, solid, surfaces);
  const std::vector<glm::vec3> local = cosine_ray_directions(options.surface_rays);
  const std::vector<glm::vec3> sphere = sphere_ray_directions(options.probe_rays);
  const auto sr = static_cast<std::size_t>(options.surface_rays);
  const auto pr = static_cast<std::size_t>(options.probe_rays);
  out.surface_hits.assign(surfaces.size() * sr, -1);
  march::parallel_ranges(surfaces.size(), [&](std::size_t first, std::size_t last) {
    for (std::size_t s = first; s < last; ++s) {
      const directional::Frame f = directional::ray_frame(grid, solid, surfaces, s);
      for (std::size_t r = 0; r < sr; ++r) {
        const glm::vec3 d = directional::frame_direction(f, local[r]);
        out.surface_hits[s * sr + r] = directional::surface_taken(
            surface_at.data(), surfaces, march::first_hit(grid.dims, occluders.data(), f.start, d), d);
      }
    }
  });
  directional::ProbeLayout layout = directional::probe_layout(grid, solid, options.lattice_stride);
  out.probe_cells = std::move(layout.probe_cells);
  out.fill_cells = std::move(layout.fill_cells);
  out.probe_hits.assign(out.probe_cells.size() * pr, -1);
  march::parallel_ranges(out.probe_cells.size(), [&](std::size_t first, std::size_t last) {
    for (std::size_t p = first; p < last; ++p) {
      const glm::vec3 start = cell_centre(grid, out.probe_cells[p]);
      for (std::size_t r = 0; r < pr; ++r) {
        out.probe_hits[p * pr + r] = directional::surface_taken(
            surface_at.data(), surfaces, march::first_hit(grid.dims, occluders.data(), start, sphere[r]), sphere[r]);
      }
    }
  });
  return out;
}

std::vector<glm::vec3> reference_gather(const DirectionalRays& rays, const std::vector<glm::vec3>& radiosity) {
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

std::vector<float> reference_surface_field(const GridSpec& grid, const DirectionalRays& rays,
                                           const std::vector<glm::vec3>& radiosity) {
  const std::size_t cells = grid.cell_count();
  const auto pr = static_cast<std::size_t>(rays.probe_rays);
  if (rays.probe_rays < 1 || rays.probe_hits.size() != rays.probe_cells.size() * pr) {
    throw UsageError("reference_surface_field: the probe ray table does not match its probes");
  }
  std::vector<float> field(cells * kDirectionalCoefficients, 0.0f);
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
    float* f = &field[c * kDirectionalCoefficients];
    const float values[12] = {s0.x * inv_rays,     sr.x * two_inv_rays, sr.y * two_inv_rays, sr.z * two_inv_rays,
                              s0.y * inv_rays,     sg.x * two_inv_rays, sg.y * two_inv_rays, sg.z * two_inv_rays,
                              s0.z * inv_rays,     sb.x * two_inv_rays, sb.y * two_inv_rays, sb.z * two_inv_rays};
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
          const float* f = &field[corner * kDirectionalCoefficients];
          for (int ch = 0; ch < 3; ++ch) v[ch] += glm::vec4(f[4 * ch], f[4 * ch + 1], f[4 * ch + 2], f[4 * ch + 3]) * w;
          weight += w;
        }
      }
    }
    if (weight > 0.0f) {
      for (glm::vec4& x : v) x /= weight;
    }
    float* f = &field[static_cast<std::size_t>(c) * kDirectionalCoefficients];
    for (int ch = 0; ch < 3; ++ch) {
      for (int q = 0; q < 4; ++q) f[4 * ch + q] = v[ch][q];
    }
  }
  return field;
}

std::vector<float> reference_light_field(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                         const SurfaceCells& surfaces, const std::vector<Light>& lights) {
  march::check_solid(grid, solid, "reference_light_field");
  march::check_surfaces(surfaces, "reference_light_field");
  const std::size_t cells = grid.cell_count();
  std::vector<float> field(cells * kDirectionalCoefficients, 0.0f);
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
      float* f = &field[c * kDirectionalCoefficients];
      for (int ch = 0; ch < 3; ++ch) {
        for (int q = 0; q < 4; ++q) f[4 * ch + q] = total[ch][q];
      }
    }
  });
  return field;
}

std::vector<glm::vec3> reference_directional_lookup(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                                    const std::vector<float>& field,
                                                    const std::vector<glm::vec3>& points,
                                                    const std::vector<glm::vec3>& normals, float offset_cells) {
  march::check_solid(grid, solid, "reference_directional_lookup");
  if (field.size() != grid.cell_count() * kDirectionalCoefficients) {
    throw UsageError("reference_directional_lookup: the field has " + std::to_string(field.size()) +
                     " values, the grid needs " + std::to_string(grid.cell_count() * kDirectionalCoefficients));
  }
  if (normals.size() != points.size()) {
    throw UsageError("reference_directional_lookup: " + std::to_string(points.size()) + " points but " +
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
          const float* f = &field[ci * kDirectionalCoefficients];
          const float ahead = (static_cast<float>(cx) + 0.5f - p.x) * n.x + (static_cast<float>(cy) + 0.5f - p.y) * n.y +
                              (static_cast<float>(cz) + 0.5f - p.z) * n.z;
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
    out[q] = e;
  }
  return out;
}

}  // namespace irvol
