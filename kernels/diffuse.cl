// The diffusion kernels of docs/method.md section 3, and light injection (section 2).
//
// Variants are chosen at build time:
//   -DKERNEL_BLUR | -DKERNEL_CONTRIBUTION | -DKERNEL_FINAL   which kernel of section 3
//   -DNEIGHBOURS=6|18|26                                     faces, + edges, + corners ("diagonal sampling")
//   -DSTORAGE_HALF                                           half instead of float light storage
//   -DVISIBILITY                                             the cell visibility extension (section 5):
//                                                            update_visibility first, then diffuse reads the
//                                                            V' it wrote
//   -DPREFETCH_ROWS=N                                        software prefetch of the leading z plane (grid.clh)
//   -DCLANG_FLOAT16                                          half runs through clang's _Float16 vectors (grid.clh)
//   -DCELLS_PER_ITEM=4|1                                     a run of 4 cells per work-item, or one cell
//   -DLIGHT_IMAGE                                            (one cell per work-item) diffuse reads A through a
//                                                            1D image over its buffer (read_imagef)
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
//                  (both computed as S * (f / divisor), as the C++ reference does: one division per cell)
//                  lit(c) = neighbours counted in S with any channel > 0
// Solid cells are computed too: they hold what surfaces look up (section 6).
// With VISIBILITY, step 3 of section 5 follows: B(c) = B(c) * V'(c) where V'(c) < threshold.
//
// The grid is padded with a solid halo (grid.clh), and solid cells store their light negated, so the
// neighbour loop is branch-free: S accumulates max(v, 0), a neighbour's light or 0. Adding 0 is exact, so the
// sums equal the reference's, which skips solid neighbours.
//
// With CELLS_PER_ITEM=4 each work-item updates a run of CELLS_PER_RUN = 4 cells along x with 16-wide vectors
// (four cells of four values): explicit SIMD that PoCL maps onto AVX-512 (its work-group vectorizer leaves
// vector-typed code alone). A run that would cross the row's end falls back to update_cell one cell at a time.
// With CELLS_PER_ITEM=1 each work-item updates one cell (update_cell), so that neighbouring work-items read
// neighbouring cells: the shape for compilers that vectorize across work-items (GPUs, Mesa's llvmpipe), where
// a work-item's 16-wide vectors would be split into scalars and its loads would stride by 64 bytes.
// The global range may be rounded up in x and y to a multiple of the work-group size (PoCL has no non-uniform
// work-groups); those work-items return at once.
#if CELLS_PER_RUN != 4
#error "update_run updates runs of 4 cells: the layout's CELLS_PER_RUN must be 4"
#endif
#if !defined(CELLS_PER_ITEM) || (CELLS_PER_ITEM != 4 && CELLS_PER_ITEM != 1)
#error "CELLS_PER_ITEM must be defined (4 or 1)"
#endif

// The light diffuse reads, A: the buffer, or with LIGHT_IMAGE an image of four float (or half) channels over the
// same buffer, which read_imagef returns as the floats load_cell gives. For llvmpipe, whose buffer loads at
// addresses that differ between work-items run one scalar load per work-item and channel, while its texture
// fetches gather (docs/devices.md).
#ifdef LIGHT_IMAGE
#if CELLS_PER_ITEM != 1
#error "LIGHT_IMAGE reads one cell per work-item: CELLS_PER_ITEM must be 1"
#endif
#define LIGHT_SOURCE __read_only image1d_buffer_t
#define LOAD_SOURCE(a, index) read_imagef(a, (int)(index))
#else
#define LIGHT_SOURCE __global const light_t*
#define LOAD_SOURCE(a, index) load_cell(a, index)
#endif

#ifdef VISIBILITY
// update_visibility (below) has written V' of this update into vis_b before diffuse runs.
#define VISIBILITY_PARAMS , __global const visibility_t *vis_b, float threshold
#define VISIBILITY_ARGS , vis_b, threshold
#else
#define VISIBILITY_PARAMS
#define VISIBILITY_ARGS
#endif

#ifdef VISIBILITY
// Section 5, step 3: the factor the light of the cell at padded index c is scaled by, V' where V' < threshold,
// else 1; V' as the cell stores it (half-rounded with half storage).
inline float visibility_factor(size_t c VISIBILITY_PARAMS) {
  const float visibility = load_visibility(vis_b, c);
  return visibility < threshold ? visibility : 1.0f;
}
#endif

// One cell, one value at a time: the definition above, for runs that cross a row's end, and every cell with one
// cell per work-item. The neighbours are written out from the layout's list (NEIGHBOUR_EACH), offsets as
// literals, in the table's order: llvmpipe computed a loop over the __constant table (unrolled or not) per
// work-item, 64-bit multiplies and table loads for every neighbour (docs/performance.md).
// Neighbour n at offset (dx, dy, dz), when it is within NEIGHBOURS: adds max(v, 0), 0 for a solid neighbour
// (grid.clh), to sum and, for the final kernel, counts it in lit when any channel is positive.
#ifdef KERNEL_FINAL
#define COUNT_LIT(v) lit += ((v).x > 0.0f || (v).y > 0.0f || (v).z > 0.0f) ? 1 : 0;
#else
#define COUNT_LIT(v)
#endif
#define ADD_NEIGHBOUR(n, dx, dy, dz)                                                                        \
  if ((n) < NEIGHBOURS) {                                                                                   \
    const float3 v =                                                                                        \
        fmax(LOAD_SOURCE(a, (size_t)((long)c + (dx) + (dy) * stride.y + (dz) * stride.z)).xyz, (float3)(0.0f)); \
    sum += v;                                                                                               \
    COUNT_LIT(v)                                                                                            \
  }

inline void update_cell(LIGHT_SOURCE a, __global light_t* b, __global const uchar* flags, long3 stride, size_t c,
                        float preservation VISIBILITY_PARAMS) {
  float3 sum = (float3)(0.0f);
#ifdef KERNEL_FINAL
  int lit = 0;
#endif
  NEIGHBOUR_EACH(ADD_NEIGHBOUR)
  const uchar flag = flags[c];
  const int count = flag & FLAG_COUNT_MASK;
  const bool solid = (flag & FLAG_SOLID) != 0;
  float3 result = (float3)(0.0f);
#if defined(KERNEL_BLUR)
  (void)count;
  (void)preservation;
  result = sum / (float)NEIGHBOURS;
#elif defined(KERNEL_CONTRIBUTION)
  if (count > 0) result = sum * (preservation / (float)count);
#else
  const int divisor = solid ? lit : count;
  if (divisor > 0) result = sum * (preservation / (float)divisor);
#endif
#ifdef VISIBILITY
  result = result * visibility_factor(c VISIBILITY_ARGS);
#endif
  store_cell(b, c, result, solid ? -1.0f : 1.0f);
}

#if CELLS_PER_ITEM == 4
// Four consecutive cells (c0 .. c0+3) as 16 values, in the same operations and order as update_cell.
// always_inline: PoCL otherwise calls it once per work-item, which measured slower (docs/performance.md).
__attribute__((always_inline)) inline void update_run(__global const light_t* a, __global light_t* b,
                                                     __global const uchar* flags, long3 stride, size_t c0,
                                                     float preservation VISIBILITY_PARAMS) {
  float16 sum = (float16)(0.0f);
#ifdef KERNEL_FINAL
  // Bit n of a lane is set when neighbour n's value in that lane is positive: lane-wise operations only, one
  // bit mask per channel; a neighbour is lit when any of its three channels has the bit. max(v, 0) is
  // positive exactly when the neighbour is open and the channel positive, as update_cell tests. (Counting per
  // neighbour instead needs shuffles across lanes, which are slow.)
  int16 lit_bits = (int16)(0);
#endif
#pragma unroll
  for (int n = 0; n < NEIGHBOURS; ++n) {
    const int3 o = NEIGHBOUR_OFFSETS[n];
    const size_t q = (size_t)((long)c0 + o.x * stride.x + o.y * stride.y + o.z * stride.z);
    const float16 v = load_run(a, q);
    const float16 masked = fmax(v, (float16)(0.0f));  // 0 for a solid neighbour (grid.clh)
    sum += masked;
#ifdef KERNEL_FINAL
    lit_bits |= isgreater(masked, (float16)(0.0f)) & (int16)(1 << n);  // relational results are -1 for true
#endif
  }
#ifdef KERNEL_FINAL
  const int4 lit = popcount(lit_bits.s048c | lit_bits.s159d | lit_bits.s26ae);
#endif
  // The four flag bytes as one aligned 32-bit load (c0 is a multiple of 4), split by shifts: vload4 and
  // convert_int4 compiled to a chain of byte extracts and inserts on PoCL. Byte n is cell i0 + n on the
  // little-endian devices OpenCL runs on.
  const uint flag_word = *(__global const uint*)(flags + c0);
  const uint4 flag = ((uint4)(flag_word) >> (uint4)(0, 8, 16, 24)) & (uint4)(0xff);
  const int4 count = convert_int4(flag & (uint4)(FLAG_COUNT_MASK));
  const int4 solid = (flag & (uint4)(FLAG_SOLID)) != (uint4)(0);  // -1 where solid
  const float4 sign = select((float4)(1.0f), (float4)(-1.0f), solid);
#if defined(KERNEL_BLUR)
  (void)count;
  (void)preservation;
  float16 result = sum / (float16)((float)NEIGHBOURS) * sign.s0000111122223333;
#else
#if defined(KERNEL_CONTRIBUTION)
  const int4 divisor = count;
#else
  const int4 divisor = select(count, lit, solid);
#endif
  // One scale per cell, f / divisor (0 where the divisor is 0), four divisions instead of sixteen, with the
  // sign folded in (exact). The C++ reference multiplies by the same f / divisor.
  const float4 scale = select(preservation / convert_float4(divisor), (float4)(0.0f), divisor == (int4)(0)) * sign;
  float16 result = sum * scale.s0000111122223333;
#endif
#ifdef VISIBILITY
  float4 factor;
  factor.s0 = visibility_factor(c0 VISIBILITY_ARGS);
  factor.s1 = visibility_factor(c0 + 1 VISIBILITY_ARGS);
  factor.s2 = visibility_factor(c0 + 2 VISIBILITY_ARGS);
  factor.s3 = visibility_factor(c0 + 3 VISIBILITY_ARGS);
  result = result * factor.s0000111122223333;  // a factor of 1 is exact
#endif
  // The fourth values stay 0 (or -0): every stored cell has 0 there and the scales are finite.
  store_run(b, c0, result);
}
#endif

// first_plane: the first plane of this launch (a core's slab of the update; 0 for the whole grid). An argument
// rather than a global offset: PoCL specializes kernels launched without an offset, and the slowest slab sets
// the update's time.
__kernel void diffuse(LIGHT_SOURCE a, __global light_t* b, __global const uchar* flags, int nx, int ny, int nz,
                      int pitch, long plane, int first_plane, float preservation VISIBILITY_PARAMS) {
  const int i0 = get_global_id(0) * CELLS_PER_ITEM;
  const int j = get_global_id(1);
  const int k = first_plane + (int)get_global_id(2);
  if (i0 >= nx || j >= ny || k >= nz) return;
  const long3 stride = padded_strides(pitch, plane);
  const size_t c0 = padded_index(i0, j, k, pitch, plane);
#if CELLS_PER_ITEM == 1
  update_cell(a, b, flags, stride, c0, preservation VISIBILITY_ARGS);
#else
  if (i0 + CELLS_PER_RUN <= nx) {
#ifdef PREFETCH_ROWS
    prefetch_light(a, c0 + (size_t)plane, (size_t)pitch, (size_t)plane * (size_t)(nz + 2 * HALO) - 1);
#endif
    update_run(a, b, flags, stride, c0, preservation VISIBILITY_ARGS);
  } else {
    for (int i = i0; i < nx; ++i) update_cell(a, b, flags, stride, c0 + (size_t)(i - i0), preservation VISIBILITY_ARGS);
  }
#endif
}

// Held sources (section 2): after the kernel has written B, each light cell is set to the summed colour of
// the lights inside it. The host aggregates lights per cell, so each work-item owns one distinct cell.
// Cells are padded indices; light cells are never solid.
// Work-item n injects cell first + n (a core's share of the cells, or all of them from 0), up to count.
__kernel void inject(__global light_t* b, __global const long* cells, __global const float4* colors, int first,
                     int count) {
  const int n = first + (int)get_global_id(0);
  if (n >= count) return;
  store_cell(b, (size_t)cells[n], colors[n].xyz, 1.0f);
}

// The start (section 2): zero light everywhere, the halo included.
__kernel void clear_light(__global light_t* a, ulong cells) {
  const size_t c = get_global_id(0);
  if (c >= cells) return;
  store_cell(a, c, (float3)(0.0f), 1.0f);
}

#ifdef VISIBILITY
// Steps 1 and 2 of section 5, a pass of its own before diffuse in the same update.
__kernel void update_visibility(__global const uchar* flags, int nx, int ny, int nz, int pitch, long plane,
                                int first_plane,
                                __global const visibility_t* vis_a, __global visibility_t* vis_b,
                                __global const int* near_a, __global int* near_b, __global const int4* light_cells,
                                int light_count) {
  const int i = get_global_id(0);
  const int j = get_global_id(1);
  const int k = first_plane + (int)get_global_id(2);
  if (i >= nx || j >= ny || k >= nz) return;
  const long3 stride = padded_strides(pitch, plane);
  const size_t c = padded_index(i, j, k, pitch, plane);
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
                                __global const int* cell_lights, int first, int count) {
  const int n = first + (int)get_global_id(0);
  if (n >= count) return;
  near_b[cells[n]] = cell_lights[n];
  store_visibility(vis_b, (size_t)cells[n], 1.0f);
}
#endif

#ifdef VISIBILITY
// Start of the extension (section 5): V = 0 in solid cells and 1 elsewhere; no nearest light anywhere. Halo
// cells hold 1 for good: a neighbour outside the grid counts as visible (docs/method.md section 5).
__kernel void init_visibility(__global const uchar* flags, __global visibility_t* vis, __global int* near, ulong cells) {
  const size_t c = get_global_id(0);
  if (c >= cells) return;
  const uchar f = flags[c];
  store_visibility(vis, c, ((f & FLAG_SOLID) && !(f & FLAG_HALO)) ? 0.0f : 1.0f);
  near[c] = NO_LIGHT;
}
#endif
