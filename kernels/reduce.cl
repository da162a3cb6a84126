// Convergence measure of docs/method.md section 4: max |B - A| over all cells and channels.
#include "grid.clh"

// Each work-group reduces a strided share of the cells in local memory, then folds its maximum into
// *result with one atomic. Non-negative floats order like their bit patterns, so atomic_max on the bits
// is a float max (a NaN, whose bits are larger than any finite value, shows up as NaN).
__kernel void max_abs_diff(__global const light_t* a, __global const light_t* b, ulong cells,
                           __global volatile uint* result, __local float* scratch) {
  const size_t lid = get_local_id(0);
  float m = 0.0f;
  for (size_t c = get_global_id(0); c < cells; c += get_global_size(0)) {
    const float3 d = fabs(load_light(b, c) - load_light(a, c));
    m = fmax(m, fmax(d.x, fmax(d.y, d.z)));
    if (isnan(d.x) || isnan(d.y) || isnan(d.z)) m = NAN;
  }
  scratch[lid] = m;
  barrier(CLK_LOCAL_MEM_FENCE);
  for (size_t half_size = get_local_size(0) / 2; half_size > 0; half_size /= 2) {
    if (lid < half_size) {
      const float other = scratch[lid + half_size];
      scratch[lid] = (isnan(other) || isnan(scratch[lid])) ? NAN : fmax(scratch[lid], other);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  if (lid == 0) atomic_max(result, as_uint(scratch[0]));
}
