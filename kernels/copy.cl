// The benchmark's denominator: the bandwidth this device achieves streaming a buffer the size of the light grid.
// Each work-item copies one float4 (or, with -DSTORAGE_HALF, one group of four halves as a uint2).
#ifdef STORAGE_HALF
typedef uint2 element_t;
#else
typedef float4 element_t;
#endif

__kernel void copy(__global const element_t* in, __global element_t* out, ulong count) {
  const size_t i = get_global_id(0);
  if (i < count) out[i] = in[i];
}
