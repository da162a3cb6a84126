// Direct light at surface cells (docs/method.md section 10). host/src/surfaces/surfaces.cpp's
// reference_direct_light operation for operation: incident_light of host/src/scene/scene.cpp, the same march
// (visible()), the same sums in the same order, so the two agree bit for bit where division and sqrt are
// correctly rounded (the host asks for -cl-fp32-correctly-rounded-divide-sqrt where the device offers it).
// Change both or neither.
//
// Defines from host/src/surfaces/direct_light.cpp:
//   LIGHTS_PER_CHUNK: lights per work-item (bounds a work-item's loop iterations: llvmpipe ends them at 65535)
//   LIGHT_SPOT, LIGHT_DIRECTIONAL, LIGHT_EMITTER: irvol::LightType's values (anything else is a point light)
//   OPEN_CELL: direct_light_impl.hpp's kOpenCell; PLANE_MARGIN: its kPlaneMargin (a float literal)
//   SUB_CELL_OCCLUDERS: DirectLightOptions::sub_cell_occluders (0 or 1)
//
// Contraction into fused multiply-adds would change roundings; the host is compiled without it too.
#pragma OPENCL FP_CONTRACT OFF

// One axis of surfaces.cpp's march: cell coordinate, step, reciprocal direction, ray parameter at the next
// boundary. Components below TINY_DIRECTION count as zero (no reciprocal overflows; flushed denormals agree).
#define TINY_DIRECTION 1e-30f

typedef struct {
  int c;
  int step;
  float inv;
  float t_max;
} axis_t;

static axis_t axis_start(float s, float d) {
  axis_t a;
  a.c = (int)floor(s);
  a.step = d > TINY_DIRECTION ? 1 : (d < -TINY_DIRECTION ? -1 : 0);
  a.inv = a.step != 0 ? 1.0f / d : 0.0f;
  a.t_max = a.step != 0 ? ((float)(a.step > 0 ? a.c + 1 : a.c) - s) * a.inv : INFINITY;
  return a;
}

static bool axis_step(axis_t* a, float s, int n) {
  a->c += a->step;
  a->t_max = ((float)(a->step > 0 ? a->c + 1 : a->c) - s) * a->inv;
  return a->c >= 0 && a->c < n;
}

// surfaces.cpp's crosses_plane(): whether the ray's piece from t_in to t_out crosses surface cell o's plane
// (planes: 2 per surface cell, (unit normal, 0), (grid-space point, 0)) or comes within PLANE_MARGIN of it.
// NaN blocks.
static bool crosses_plane(__global const float4* planes, int o, float3 s, float3 d, float t_in, float t_out) {
  const float3 n = planes[2 * (size_t)o].xyz;
  const float3 p = planes[2 * (size_t)o + 1].xyz;
  const float ax = s.x + d.x * t_in - p.x;
  const float ay = s.y + d.y * t_in - p.y;
  const float az = s.z + d.z * t_in - p.z;
  const float bx = s.x + d.x * t_out - p.x;
  const float by = s.y + d.y * t_out - p.y;
  const float bz = s.z + d.z * t_out - p.z;
  const float a = n.x * ax + n.y * ay + n.z * az;
  const float b = n.x * bx + n.y * by + n.z * bz;
  const float m = PLANE_MARGIN;
  return !((a > m && b > m) || (a < -m && b < -m));
}

// surfaces.cpp's visible(): Amanatides-Woo in grid space from s along d (the segment ends at t_end = 1; a
// directional light's never does, t_end infinite). Visible when it leaves the grid, reaches the end cell or
// passes the segment's end before a blocking cell; the start and end cells never block. occluders: per cell
// OPEN_CELL, a solid cell without a surface (blocks), or a surface cell's index (blocks where the piece of the
// ray inside the cell crosses its plane; always without SUB_CELL_OCCLUDERS). Scalar axes rather than arrays
// indexed by the chosen axis: compilers that vectorize across work-items (llvmpipe) turn those into per-lane
// memory traffic.
static bool visible(__global const int* occluders, __global const float4* planes, int nx, int ny, int nz, float3 s,
                    float3 d, long end_index, float t_end) {
  if (!(s.x >= 0.0f && s.x < (float)nx)) return true;
  if (!(s.y >= 0.0f && s.y < (float)ny)) return true;
  if (!(s.z >= 0.0f && s.z < (float)nz)) return true;
  axis_t x = axis_start(s.x, d.x);
  axis_t y = axis_start(s.y, d.y);
  axis_t z = axis_start(s.z, d.z);
  const long stride_y = nx;
  const long stride_z = (long)nx * ny;
  long index = x.c + stride_y * y.c + stride_z * z.c;
  if (index == end_index) return true;
  const int max_steps = nx + ny + nz;
  const bool sub_cell = SUB_CELL_OCCLUDERS;
  for (int n = 0; n < max_steps; ++n) {
    float t_in;
    if (x.t_max <= y.t_max && x.t_max <= z.t_max) {
      if (x.t_max > t_end) return true;
      t_in = x.t_max;
      if (!axis_step(&x, s.x, nx)) return true;
      index += x.step;
    } else if (y.t_max <= z.t_max) {
      if (y.t_max > t_end) return true;
      t_in = y.t_max;
      if (!axis_step(&y, s.y, ny)) return true;
      index += y.step * stride_y;
    } else {
      if (z.t_max > t_end) return true;
      t_in = z.t_max;
      if (!axis_step(&z, s.z, nz)) return true;
      index += z.step * stride_z;
    }
    if (index == end_index) return true;
    const int o = occluders[index];
    if (o == OPEN_CELL) continue;
    if (o < 0) return false;
    if (!sub_cell) return false;
    float t_out = x.t_max < y.t_max ? x.t_max : y.t_max;
    t_out = z.t_max < t_out ? z.t_max : t_out;
    t_out = t_end < t_out ? t_end : t_out;
    if (crosses_plane(planes, o, s, d, t_in, t_out)) return false;
  }
  return true;
}

// The linear index of the cell of grid point p, or -1 outside the grid (surfaces.cpp's cell_index_of).
static long cell_index_of(int nx, int ny, int nz, float3 p) {
  if (!(p.x >= 0.0f && p.x < (float)nx) || !(p.y >= 0.0f && p.y < (float)ny) || !(p.z >= 0.0f && p.z < (float)nz)) {
    return -1;
  }
  return (long)floor(p.x) + (long)nx * ((long)floor(p.y) + (long)ny * (long)floor(p.z));
}

// One work-item per (surface cell, chunk of LIGHTS_PER_CHUNK lights): the chunk's sum, lights in order from 0.
// cells: 3 per surface cell: (world position, double-sided), (unit normal, 0), (grid-space ray start, 0).
// lights: 5 per light: (world position, 0), (colour, type), (direction, range), (cos outer, cos inner, 0, 0),
// (grid-space ray end (a directional light: the direction towards it), 0). occluders, planes: visible()'s.
// partial[chunk * cell_count + cell]. The global size's first dimension is rounded up: guard.
__kernel void direct_light(__global const float4* cells, uint cell_count, __global const float4* lights,
                           uint light_count, __global const int* occluders, __global const float4* planes, int nx,
                           int ny, int nz, __global float4* partial) {
  const uint s = (uint)get_global_id(0);
  const uint chunk = (uint)get_global_id(1);
  if (s >= cell_count) return;
  const float4 cell0 = cells[3 * (size_t)s];
  const float3 p = cell0.xyz;
  const bool double_sided = cell0.w != 0.0f;
  const float3 n = cells[3 * (size_t)s + 1].xyz;
  const float3 start = cells[3 * (size_t)s + 2].xyz;
  const uint first = chunk * (uint)LIGHTS_PER_CHUNK;
  const uint last = min(light_count, first + (uint)LIGHTS_PER_CHUNK);
  float3 sum = (float3)(0.0f, 0.0f, 0.0f);
  for (uint l = first; l < last; ++l) {
    const float3 light_position = lights[5 * (size_t)l].xyz;
    const float4 colour_type = lights[5 * (size_t)l + 1];
    const float4 direction_range = lights[5 * (size_t)l + 2];
    const float2 cones = lights[5 * (size_t)l + 3].xy;
    const float3 end = lights[5 * (size_t)l + 4].xyz;
    const int type = (int)colour_type.w;
    const float3 dir = direction_range.xyz;
    const float range = direction_range.w;

    // scene.cpp's incident_light.
    float3 to_light;
    float3 irradiance;
    if (type == LIGHT_DIRECTIONAL) {
      to_light = (float3)(-dir.x, -dir.y, -dir.z);
      irradiance = colour_type.xyz;
    } else {
      const float dx = light_position.x - p.x;
      const float dy = light_position.y - p.y;
      const float dz = light_position.z - p.z;
      const float distance2 = dx * dx + dy * dy + dz * dz;
      if (!(distance2 > 0.0f)) continue;
      const float distance = sqrt(distance2);
      to_light = (float3)(dx / distance, dy / distance, dz / distance);
      float factor = 1.0f / distance2;
      const float axis_cos = -(dir.x * to_light.x + dir.y * to_light.y + dir.z * to_light.z);
      if (type == LIGHT_SPOT) {
        const float cos_outer = cones.x;
        const float cos_inner = cones.y;
        const float width = cos_inner - cos_outer;
        float t = (axis_cos - cos_outer) / (1e-3f < width ? width : 1e-3f);
        t = t < 0.0f ? 0.0f : (1.0f < t ? 1.0f : t);
        factor *= t * t;
      } else if (type == LIGHT_EMITTER) {
        factor *= 0.0f < axis_cos ? axis_cos : 0.0f;
      }
      if (range > 0.0f) {
        const float q = distance / range;
        float window = 1.0f - q * q * q * q;
        window = window < 0.0f ? 0.0f : (1.0f < window ? 1.0f : window);
        factor *= window;
      }
      irradiance = (float3)(colour_type.x * factor, colour_type.y * factor, colour_type.z * factor);
    }
    if (irradiance.x == 0.0f && irradiance.y == 0.0f && irradiance.z == 0.0f) continue;
    const float d = n.x * to_light.x + n.y * to_light.y + n.z * to_light.z;
    const float cosine = double_sided ? fabs(d) : (0.0f < d ? d : 0.0f);
    if (!(cosine > 0.0f)) continue;
    const bool directional = type == LIGHT_DIRECTIONAL;
    const float3 ray = directional ? end : (float3)(end.x - start.x, end.y - start.y, end.z - start.z);
    const long end_index = directional ? -1 : cell_index_of(nx, ny, nz, end);
    if (!visible(occluders, planes, nx, ny, nz, start, ray, end_index, directional ? INFINITY : 1.0f)) continue;
    sum = (float3)(sum.x + irradiance.x * cosine, sum.y + irradiance.y * cosine, sum.z + irradiance.z * cosine);
  }
  partial[(size_t)chunk * cell_count + s] = (float4)(sum, 0.0f);
}

// The chunks' sums per surface cell, in chunk order (the reference's order). Rounded-up global size: guard.
__kernel void sum_chunks(__global const float4* partial, uint cell_count, uint chunks, __global float4* out) {
  const uint s = (uint)get_global_id(0);
  if (s >= cell_count) return;
  float4 total = partial[s];
  for (uint c = 1; c < chunks; ++c) {
    const float4 p = partial[(size_t)c * cell_count + s];
    total = (float4)(total.x + p.x, total.y + p.y, total.z + p.z, 0.0f);
  }
  out[s] = total;
}
