// Direct light at surface cells (docs/method.md section 10). host/src/surfaces/surfaces.cpp's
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
//
// Contraction into fused multiply-adds would change roundings; the host is compiled without it too.
#pragma OPENCL FP_CONTRACT OFF

#include "march.clh"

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
    const float3 end = lights[5 * (size_t)l + 4].xyz;
    float3 to_light;
    const float3 irradiance = incident_light(lights, l, p, &to_light);
    if (irradiance.x == 0.0f && irradiance.y == 0.0f && irradiance.z == 0.0f) continue;
    const float d = n.x * to_light.x + n.y * to_light.y + n.z * to_light.z;
    const float cosine = double_sided ? fabs(d) : (0.0f < d ? d : 0.0f);
    if (!(cosine > 0.0f)) continue;
    const bool directional = (int)lights[5 * (size_t)l + 1].w == LIGHT_DIRECTIONAL;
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
