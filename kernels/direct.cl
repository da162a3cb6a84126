// Direct light at surface cells (docs/method.md section 10). host/src/reference/direct_light_reference.cpp's
// reference_direct_light operation for operation: incident_light of host/src/scene/scene.cpp, the same march
// (march.clh's visible()), the same sums in the same order, so the two agree bit for bit where division and sqrt are
// correctly rounded (the host asks for -cl-fp32-correctly-rounded-divide-sqrt where the device offers it).
// Change both or neither.
//
// Defines from host/src/surfaces/direct_light.cpp:
//   LIGHTS_PER_CHUNK: lights per work-item (bounds a work-item's loop iterations: llvmpipe ends them at 65535)
//   LIGHT_SPOT, LIGHT_DIRECTIONAL, LIGHT_EMITTER: irvol::LightType's values (anything else is a point light)
//   OPEN_CELL: direct_light_impl.hpp's kOpenCell; PLANE_MARGIN: its kPlaneMargin (a float literal)
//   SUB_CELL_OCCLUDERS: DirectLightOptions::sub_cell_occluders (0 or 1)
//   LIGHT_FIELD: the lights model's gather field instead (docs/method.md section 12, gather_reference.cpp's
//     reference_light_field, built by gather_volume.cpp): per open cell every direction, no cosine, and the
//     sums are the field's coefficients (c0 += I / 4, c1 += (I / 2) w per channel), 3 float4 per work-item.
//     The incident light is written once, here, for both (a function for it measured slower on PoCL).
//
// Contraction into fused multiply-adds would change roundings; the host is compiled without it too.
#pragma OPENCL FP_CONTRACT OFF

#include "march.clh"

// One work-item per (surface cell, chunk of LIGHTS_PER_CHUNK lights): the chunk's sum, lights in order from 0.
// cells: 3 per surface cell: (world position, double-sided), (unit normal, 0), (grid-space ray start, 0); with
// LIGHT_FIELD 3 per open cell: (world centre, 0), (0, 0, 0, 0), (grid-space centre, 0).
// lights: 5 per light: (world position, 0), (colour, type), (direction, range), (cos outer, cos inner, 0, 0),
// (grid-space ray end (a directional light: the direction towards it), 0). occluders, planes: visible()'s.
// partial[chunk * cell_count + cell] (LIGHT_FIELD: partial[3 * (chunk * cell_count + cell) + channel]). The
// global size's first dimension is rounded up: guard.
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
#ifdef LIGHT_FIELD
  (void)double_sided;
  (void)n;
  float4 fr = (float4)(0.0f), fg = (float4)(0.0f), fb = (float4)(0.0f);
#else
  float3 sum = (float3)(0.0f, 0.0f, 0.0f);
#endif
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
#ifndef LIGHT_FIELD
    const float d = n.x * to_light.x + n.y * to_light.y + n.z * to_light.z;
    const float cosine = double_sided ? fabs(d) : (0.0f < d ? d : 0.0f);
    if (!(cosine > 0.0f)) continue;
#endif
    const bool directional = type == LIGHT_DIRECTIONAL;
    const float3 ray = directional ? end : (float3)(end.x - start.x, end.y - start.y, end.z - start.z);
    const long end_index = directional ? -1 : cell_index_of(nx, ny, nz, end);
    if (!visible(occluders, planes, nx, ny, nz, start, ray, end_index, directional ? INFINITY : 1.0f)) continue;
#ifdef LIGHT_FIELD
    const float3 w = to_light;
    const float3 q = (float3)(irradiance.x * 0.25f, irradiance.y * 0.25f, irradiance.z * 0.25f);
    const float3 h = (float3)(irradiance.x * 0.5f, irradiance.y * 0.5f, irradiance.z * 0.5f);
    fr = (float4)(fr.x + q.x, fr.y + h.x * w.x, fr.z + h.x * w.y, fr.w + h.x * w.z);
    fg = (float4)(fg.x + q.y, fg.y + h.y * w.x, fg.z + h.y * w.y, fg.w + h.y * w.z);
    fb = (float4)(fb.x + q.z, fb.y + h.z * w.x, fb.z + h.z * w.y, fb.w + h.z * w.z);
#else
    sum = (float3)(sum.x + irradiance.x * cosine, sum.y + irradiance.y * cosine, sum.z + irradiance.z * cosine);
#endif
  }
#ifdef LIGHT_FIELD
  const size_t at = 3 * ((size_t)chunk * cell_count + s);
  partial[at] = fr;
  partial[at + 1] = fg;
  partial[at + 2] = fb;
#else
  partial[(size_t)chunk * cell_count + s] = (float4)(sum, 0.0f);
#endif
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
