// The diffusion kernels of METHOD.md section 3, and light injection (section 2).
//
// Variants are chosen at build time:
//   -DKERNEL_BLUR | -DKERNEL_CONTRIBUTION | -DKERNEL_FINAL   which kernel of section 3
//   -DNEIGHBOURS=6|18|26                                     faces, + edges, + corners ("diagonal sampling")
//   -DSTORAGE_HALF                                           half instead of float light storage
//   -DVISIBILITY                                             the cell visibility extension (section 5), fused:
//                                                            nearest light, V and the light in one pass
//   -DVISIBILITY_TWO_PASS                                    with VISIBILITY: update_visibility first, then
//                                                            diffuse reads the V' it wrote (same results)
// Every update reads only buffer A and writes only buffer B (double buffering, section 1).
#include "grid.clh"
#ifdef VISIBILITY
#include "visibility.clh"
#endif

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
// With VISIBILITY, step 3 of section 5 follows: B(c) = B(c) * V'(c) where V'(c) < threshold.
//
// The grid is padded with a solid halo (grid.clh), and each cell's fourth value is its open mask, so the
// neighbour loop is branch-free: S accumulates v.xyz * v.w. Adding v * 1 or v * 0 is exact, so the sums equal
// the reference's, which skips solid neighbours. The global range may be rounded up in x and y to a multiple
// of the work-group size (PoCL has no non-uniform work-groups); those work-items return at once.
__kernel void diffuse(__global const light_t* a, __global light_t* b, __global const uchar* flags, int nx, int ny,
                      int nz, float preservation
#ifdef VISIBILITY
                      ,
                      __global const visibility_t* vis_a, __global visibility_t* vis_b, __global const int* near_a,
                      __global int* near_b, __global const int4* light_cells, int light_count, float threshold
#endif
) {
  const int i = get_global_id(0);
  const int j = get_global_id(1);
  const int k = get_global_id(2);
  if (i >= nx || j >= ny || k >= nz) return;
  const long3 stride = (long3)(1, nx + 2, (long)(nx + 2) * (ny + 2));
  const size_t c = padded_index(i, j, k, nx, ny);

  float3 sum = (float3)(0.0f);
#ifdef KERNEL_FINAL
  int lit = 0;
#endif
#pragma unroll
  for (int n = 0; n < NEIGHBOURS; ++n) {
    const int3 o = NEIGHBOUR_OFFSETS[n];
    const float4 v = load_cell(a, (size_t)((long)c + o.x * stride.x + o.y * stride.y + o.z * stride.z));
    sum += v.xyz * v.w;
#ifdef KERNEL_FINAL
    lit += (v.w > 0.0f && (v.x > 0.0f || v.y > 0.0f || v.z > 0.0f)) ? 1 : 0;
#endif
  }

  const uchar flag = flags[c];
  const int count = flag & FLAG_COUNT_MASK;
  const bool solid = (flag & FLAG_SOLID) != 0;
  float3 result = (float3)(0.0f);
#if defined(KERNEL_BLUR)
  (void)count;
  (void)preservation;
  result = sum / (float)NEIGHBOURS;
#elif defined(KERNEL_CONTRIBUTION)
  if (count > 0) result = sum / (float)count * preservation;
#else
  const int divisor = solid ? lit : count;
  if (divisor > 0) result = sum / (float)divisor * preservation;
#endif
#ifdef VISIBILITY
#ifndef VISIBILITY_TWO_PASS
  const int3 cell = (int3)(i, j, k);
  const int nearest = nearest_light(cell, c, stride, flags, near_a, light_cells, light_count);
  near_b[c] = nearest;
  store_visibility(vis_b, c, cell_visibility(cell, c, stride, solid, nearest, vis_a, light_cells));
#else
  (void)vis_a;
  (void)near_a;
  (void)near_b;
  (void)light_cells;
  (void)light_count;
#endif
  // The light is scaled by the V' the cell stores (half-rounded with half storage), in both variants.
  const float visibility = load_visibility(vis_b, c);
  if (visibility < threshold) result = result * visibility;
#endif
  store_cell(b, c, result, solid ? 0.0f : 1.0f);
}

// Held sources (section 2): after the kernel has written B, each light cell is set to the summed colour of
// the lights inside it. The host aggregates lights per cell, so each work-item owns one distinct cell.
// Cells are padded indices; light cells are never solid.
__kernel void inject(__global light_t* b, __global const long* cells, __global const float4* colors, int count) {
  const int n = get_global_id(0);
  if (n >= count) return;
  store_cell(b, (size_t)cells[n], colors[n].xyz, 1.0f);
}

// The start (section 2): zero light everywhere, with each cell's open mask; the halo included.
__kernel void clear_light(__global light_t* a, __global const uchar* flags, ulong cells) {
  const size_t c = get_global_id(0);
  if (c >= cells) return;
  store_cell(a, c, (float3)(0.0f), (flags[c] & FLAG_SOLID) ? 0.0f : 1.0f);
}

#if defined(VISIBILITY) && defined(VISIBILITY_TWO_PASS)
// Steps 1 and 2 of section 5 as their own pass, before diffuse in the same update.
__kernel void update_visibility(__global const uchar* flags, int nx, int ny, int nz, __global const visibility_t* vis_a,
                                __global visibility_t* vis_b, __global const int* near_a, __global int* near_b,
                                __global const int4* light_cells, int light_count) {
  const int i = get_global_id(0);
  const int j = get_global_id(1);
  const int k = get_global_id(2);
  if (i >= nx || j >= ny || k >= nz) return;
  const long3 stride = (long3)(1, nx + 2, (long)(nx + 2) * (ny + 2));
  const size_t c = padded_index(i, j, k, nx, ny);
  const int3 cell = (int3)(i, j, k);
  const int nearest = nearest_light(cell, c, stride, flags, near_a, light_cells, light_count);
  near_b[c] = nearest;
  store_visibility(vis_b, c, cell_visibility(cell, c, stride, (flags[c] & FLAG_SOLID) != 0, nearest, vis_a, light_cells));
}
#endif

#ifdef VISIBILITY
// With the extension, a light cell's nearest light is its lowest-index light (distance 0 wins, ties go to
// the lower index) and its visibility 1 (section 5, steps 1 and 2). Not run at the start, where nearest
// lights begin as none.
__kernel void inject_visibility(__global visibility_t* vis_b, __global int* near_b, __global const long* cells,
                                __global const int* cell_lights, int count) {
  const int n = get_global_id(0);
  if (n >= count) return;
  near_b[cells[n]] = cell_lights[n];
  store_visibility(vis_b, (size_t)cells[n], 1.0f);
}
#endif

#ifdef VISIBILITY
// Start of the extension (section 5): V = 0 in solid cells and 1 elsewhere; no nearest light anywhere. Halo
// cells hold 1 for good: METHOD.md counts a neighbour outside the grid as visible.
__kernel void init_visibility(__global const uchar* flags, __global visibility_t* vis, __global int* near, ulong cells) {
  const size_t c = get_global_id(0);
  if (c >= cells) return;
  const uchar f = flags[c];
  store_visibility(vis, c, ((f & FLAG_SOLID) && !(f & FLAG_HALO)) ? 0.0f : 1.0f);
  near[c] = NO_LIGHT;
}
#endif
