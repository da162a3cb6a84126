// The benchmark's denominator: the bandwidth this device achieves streaming a buffer the size of the light grid.
// Three ways, as diffuse.cl reads and writes the light; the host keeps the fastest, so the ceiling is the
// highest. copy: one run of four float4 cells (64 bytes) per work-item, the granularity of diffuse.cl's runs.
// copy_cells: one float4 cell per work-item. copy_image: one cell per work-item read through a 1D image over
// the input buffer (diffuse.cl's LIGHT_IMAGE), written to the output buffer.
__kernel void copy(__global const float16* in, __global float16* out, ulong runs) {
  const size_t i = get_global_id(0);
  if (i < runs) out[i] = in[i];
}

__kernel void copy_cells(__global const float4* in, __global float4* out, ulong cells) {
  const size_t i = get_global_id(0);
  if (i < cells) out[i] = in[i];
}

__kernel void copy_image(__read_only image1d_buffer_t in, __global float4* out, ulong cells) {
  const size_t i = get_global_id(0);
  if (i < cells) out[i] = read_imagef(in, (int)i);
}
