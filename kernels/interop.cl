// CL/GL interop (Simulation::copy_light_to, docs/interop.md): the light of the interior cells, unpadded and x
// fastest, as the RGBA texels glTexSubImage3D reads from a pixel-unpack buffer into the renderer's 3D texture.
// The light is load_light()'s, which is what Simulation::download_light() gives (solid cells' sign dropped);
// alpha is 1, as OpenGL fills it in for the host copy's RGB upload, so both paths leave the same texture.
#include "grid.clh"

__kernel void light_to_rgba32f(__global const light_t* light, int nx, int ny, int nz, int pitch, long plane,
                               __global float4* out) {
  const int i = get_global_id(0), j = get_global_id(1), k = get_global_id(2);
  if (i >= nx || j >= ny || k >= nz) return;
  const float3 v = load_light(light, padded_index(i, j, k, pitch, plane));
  out[(size_t)i + (size_t)nx * ((size_t)j + (size_t)ny * (size_t)k)] = (float4)(v, 1.0f);
}

// Halves through vstore_half4_rte (no cl_khr_fp16 needed), rounded to nearest even as OpenGL rounds the host
// copy's floats, and clamped to the largest finite half as half storage is, so bright light never becomes
// infinity in the texture.
__kernel void light_to_rgba16f(__global const light_t* light, int nx, int ny, int nz, int pitch, long plane,
                               __global half* out) {
  const int i = get_global_id(0), j = get_global_id(1), k = get_global_id(2);
  if (i >= nx || j >= ny || k >= nz) return;
  const float3 v = fmin(load_light(light, padded_index(i, j, k, pitch, plane)), (float3)(65504.0f));
  vstore_half4_rte((float4)(v, 1.0f), (size_t)i + (size_t)nx * ((size_t)j + (size_t)ny * (size_t)k), out);
}
