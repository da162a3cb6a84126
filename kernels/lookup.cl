// Irradiance lookup of docs/method.md section 6: trilinear interpolation of cell-centre light values.
//
// Points arrive in grid space (the host applies the inverse of gridToWorld, so this kernel and the C++
// reference see the same floats); normals arrive as unit grid-space directions, or zero for none.
// -DNORMAL_AWARE selects the thesis's further-work lookup: the sample moves `offset` cells along the normal,
// and solid or unlit corner samples are left out of the interpolation (weights renormalised), so thin walls
// are not lit from both sides and edges are not darkened; when every corner is left out the plain
// interpolation is used. Light and flags are the simulation's padded buffers (grid.clh).
#include "grid.clh"

__kernel void lookup(__global const light_t* light, __global const uchar* flags, int nx, int ny, int nz,
                     int pitch, long plane, __global const float4* points, __global const float4* normals, float offset, int count,
                     __global float4* out) {
  const int p = get_global_id(0);
  if (p >= count) return;
  float3 g = points[p].xyz;
#ifdef NORMAL_AWARE
  g = g + normals[p].xyz * offset;
#else
  (void)normals;
  (void)offset;
#endif
  // Cell centres sit at integer + 0.5: shift so the lower corner sample is floor(u).
  const float3 u = g - (float3)(0.5f);
  const float3 base = floor(u);
  const float3 t = u - base;
  const int3 lower = convert_int3(base);
  const int3 last = (int3)(nx - 1, ny - 1, nz - 1);

  float3 plain = (float3)(0.0f);
  float3 kept = (float3)(0.0f);
  float kept_weight = 0.0f;
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        const int3 c = clamp(lower + (int3)(dx, dy, dz), (int3)(0), last);
        const float wx = dx ? t.x : 1.0f - t.x;
        const float wy = dy ? t.y : 1.0f - t.y;
        const float wz = dz ? t.z : 1.0f - t.z;
        const float w = wx * wy * wz;
        const size_t ci = padded_index(c.x, c.y, c.z, pitch, plane);
        const float3 v = load_light(light, ci);
        plain += v * w;
#ifdef NORMAL_AWARE
        const bool lit = v.x > 0.0f || v.y > 0.0f || v.z > 0.0f;
        if (!(flags[ci] & FLAG_SOLID) && lit) {
          kept += v * w;
          kept_weight += w;
        }
#endif
      }
    }
  }
#ifdef NORMAL_AWARE
  out[p] = (float4)(kept_weight > 0.0f ? kept / kept_weight : plain, 0.0f);
#else
  (void)flags;
  (void)kept;
  (void)kept_weight;
  out[p] = (float4)(plain, 0.0f);
#endif
}
