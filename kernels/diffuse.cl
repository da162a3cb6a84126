// The diffusion kernels of METHOD.md section 3, and light injection (section 2).
//
// Variants are chosen at build time:
//   -DKERNEL_BLUR | -DKERNEL_CONTRIBUTION | -DKERNEL_FINAL   which kernel of section 3
//   -DNEIGHBOURS=6|18|26                                     faces, + edges, + corners ("diagonal sampling")
//   -DSTORAGE_HALF                                           half instead of float light storage
// Every update reads only buffer A and writes only buffer B (double buffering, section 1).
#include "grid.clh"

#ifndef NEIGHBOURS
#error "NEIGHBOURS must be defined (6, 18 or 26)"
#endif
#if !defined(KERNEL_BLUR) && !defined(KERNEL_CONTRIBUTION) && !defined(KERNEL_FINAL)
#error "one of KERNEL_BLUR, KERNEL_CONTRIBUTION, KERNEL_FINAL must be defined"
#endif

// One update of one cell c = (i, j, k):
//   S      = sum over inside, non-solid neighbours n of A(n)        (cells outside the grid do not exist)
//   blur:          B = S / NEIGHBOURS                                (full neighbour count, whatever the borders)
//   contribution:  B = S / count(c) * f,  0 where count(c) = 0       (f = 1 means no preservation)
//   final:         B = S / count(c) * f  if c is not solid,
//                  B = S / lit(c) * f    if c is solid and lit(c) > 0, else 0,
//                  lit(c) = neighbours counted in S with any channel > 0
// Solid cells are computed too: they hold what surfaces look up (section 6).
__kernel void diffuse(__global const light_t* a, __global light_t* b, __global const uchar* flags, int nx, int ny,
                      int nz, float preservation) {
  const int i = get_global_id(0);
  const int j = get_global_id(1);
  const int k = get_global_id(2);
  if (i >= nx || j >= ny || k >= nz) return;

  float3 sum = (float3)(0.0f);
#ifdef KERNEL_FINAL
  int lit = 0;
#endif
  for (int n = 0; n < NEIGHBOURS; ++n) {
    const int3 q = (int3)(i, j, k) + NEIGHBOUR_OFFSETS[n];
    if (!cell_inside(q, nx, ny, nz)) continue;
    const size_t qi = cell_index(q.x, q.y, q.z, nx, ny);
    if (flags[qi] & FLAG_SOLID) continue;
    const float3 v = load_light(a, qi);
    sum += v;
#ifdef KERNEL_FINAL
    lit += (v.x > 0.0f || v.y > 0.0f || v.z > 0.0f) ? 1 : 0;
#endif
  }

  const size_t c = cell_index(i, j, k, nx, ny);
  const uchar flag = flags[c];
  const int count = flag & FLAG_COUNT_MASK;
  float3 result = (float3)(0.0f);
#if defined(KERNEL_BLUR)
  (void)count;
  (void)preservation;
  result = sum / (float)NEIGHBOURS;
#elif defined(KERNEL_CONTRIBUTION)
  if (count > 0) result = sum / (float)count * preservation;
#else
  const int divisor = (flag & FLAG_SOLID) ? lit : count;
  if (divisor > 0) result = sum / (float)divisor * preservation;
#endif
  store_light(b, c, result);
}

// Held sources (section 2): after the kernel has written B, each light cell is set to the summed colour of
// the lights inside it. The host aggregates lights per cell, so each work-item owns one distinct cell.
__kernel void inject(__global light_t* b, __global const int* cells, __global const float4* colors, int count) {
  const int n = get_global_id(0);
  if (n >= count) return;
  store_light(b, (size_t)cells[n], colors[n].xyz);
}
