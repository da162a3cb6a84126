// The benchmark's denominator: the bandwidth this device achieves streaming a buffer the size of the light grid.
// Each work-item copies one run of four float4 cells (64 bytes), the granularity of diffuse.cl's runs, which
// on PoCL also gives a higher bandwidth than one float4 per work-item, so the ceiling is the higher one.
__kernel void copy(__global const float16* in, __global float16* out, ulong runs) {
  const size_t i = get_global_id(0);
  if (i < runs) out[i] = in[i];
}
