// The gather volume, a directional irradiance volume (docs/method.md section 12).
// host/src/reference/gather_reference.cpp's references operation for operation (the same march, march.clh; the
// same sums in the same order; no contraction into fused multiply-adds on either side), so the ray tables agree
// exactly and the sums to rounding. Change both or neither.
//
// Defines from host/src/gather/gather_volume.cpp: march.clh's (OPEN_CELL, PLANE_MARGIN, SUB_CELL_OCCLUDERS),
// and for a field stored as halves StorageFormat's: STORAGE_HALF and FIELD_MAX (the largest value it keeps).
//
// The field: 3 planes (R, G, B) of cell_count float4 each, (c0, c1.x, c1.y, c1.z), E(n) = max(0, c0 + c1 . n);
// plane ch, cell c at [ch * cell_count + c], cells x fastest, unpadded. Every launch's first dimension is
// rounded up (PoCL has no non-uniform work-groups): each kernel guards.
#pragma OPENCL FP_CONTRACT OFF

#include "march.clh"

#ifdef STORAGE_HALF
#ifndef FIELD_MAX
#error "FIELD_MAX (StorageFormat::largest_value of half storage) comes from the host"
#endif
typedef half field_t;
inline float4 load_field(__global const half* f, size_t i) { return vload_half4(i, f); }
// Clamped to the largest finite half: HDR light must not turn into infinity.
inline void store_field(__global half* f, size_t i, float4 v) {
  vstore_half4(fmax(fmin(v, (float4)(FIELD_MAX)), (float4)(-FIELD_MAX)), i, f);
}
#else
typedef float4 field_t;
inline float4 load_field(__global const float4* f, size_t i) { return f[i]; }
inline void store_field(__global float4* f, size_t i, float4 v) { f[i] = v; }
#endif

// The surface cell a ray that entered solid cell `cell` along d takes (gather_impl.hpp's surface_taken, on slots):
// surface_at[cell] = the slots of its surface cells (-1: none; the second -1 unless the cell has two sides); of
// two, the one whose normal has the lower dot product with d (the side facing the ray; ties: the first). -1 for
// none or for no cell.
// Every read is of a valid index whatever the branches. On llvmpipe (rusticl), a call with cell -1 was seen to return
// garbage all the same, so the callers also test the cell first.
static int surface_taken(__global const int2* surface_at, __global const float4* normals, long cell, float3 d) {
  const int2 sc = surface_at[cell < 0 ? 0 : cell];
  const float3 n0 = normals[sc.x < 0 ? 0 : sc.x].xyz;
  const float3 n1 = normals[sc.y < 0 ? 0 : sc.y].xyz;
  const float d0 = n0.x * d.x + n0.y * d.y + n0.z * d.z;
  const float d1 = n1.x * d.x + n1.y * d.y + n1.z * d.z;
  const int two_sided = d1 < d0 ? sc.y : sc.x;
  return cell < 0 || sc.x < 0 ? -1 : (sc.y < 0 ? sc.x : two_sided);
}

// The surface cells and probes live in slots that keep their place while the geometry changes (a new surface cell
// takes a free slot), so that a ray the change cannot reach keeps its table entry untouched. A surface slot is in
// use where active[slot] is 1; a probe slot where probe_cells[slot] >= 0.

// Surface slot s's ray along local direction l: frames hold 4 per slot, (grid-space start, 0), (t1, 0), (t2, 0),
// (n, 0), and the ray's direction is t1 l.x + t2 l.y + n l.z.
static float3 surface_ray_direction(__global const float4* frames, uint s, float3 l) {
  const float3 t1 = frames[4 * (size_t)s + 1].xyz;
  const float3 t2 = frames[4 * (size_t)s + 2].xyz;
  const float3 n = frames[4 * (size_t)s + 3].xyz;
  return (float3)(t1.x * l.x + t2.x * l.y + n.x * l.z, t1.y * l.x + t2.y * l.y + n.y * l.z,
                  t1.z * l.x + t2.z * l.y + n.z * l.z);
}

static float3 probe_ray_start(int c, int nx, int ny) {
  const int i = c % nx;
  const int j = (c / nx) % ny;
  const int k = c / (nx * ny);
  return (float3)((float)i + 0.5f, (float)j + 0.5f, (float)k + 0.5f);
}

// first_hit, or with empty-space skipping where the host asks for it (CLEARANCE_MAX, clearance the field of the
// solid mask): the same cell either way. occluders: march.clh's occluder map on slots (OPEN_CELL, a solid cell
// without a surface, or the slot of the cell's surface cell whose planes block); planes: HIT_PLANES float4 per slot.
static long2 march_first_hit(__global const uchar* solid, __global const uchar* clearance,
                             __global const int* occluders, __global const float4* planes, int nx, int ny, int nz,
                             float3 s, float3 d) {
#ifdef CLEARANCE_MAX
  (void)solid;
  return first_hit_clear(clearance, occluders, planes, nx, ny, nz, s, d);
#else
  (void)clearance;
  return first_hit(solid, occluders, planes, nx, ny, nz, s, d);
#endif
}

// gather_impl.hpp's surface_taken_at_hit: the hit cell's surface cell, or where it has none the passed cell's.
static int surface_taken_at_hit(__global const int2* surface_at, __global const float4* normals, long hit, long passed,
                                float3 d) {
  // Both read at valid cells and then chosen: branches around the reads were seen to give garbage on llvmpipe.
  const int at_hit = surface_taken(surface_at, normals, hit < 0 ? 0 : hit, d);
  const int at_passed = surface_taken(surface_at, normals, passed < 0 ? 0 : passed, d);
  return hit < 0 ? -1 : (at_hit >= 0 ? at_hit : (passed < 0 ? -1 : at_passed));
}

// The ray tables hold the cell each ray meets first (first_hit: the march depends on the solid mask and on the
// planes of the surface cells it passes), and the surface cell it takes from there (surface_taken), which depends on
// the surface cells too: after a change of geometry a ray may keep its hit cell, but its surface cell is taken again.

// One work-item per (surface cell s, ray r).
__kernel void trace_surface_rays(__global const float4* frames, __global const uchar* active, uint count,
                                 __global const float4* local_dirs, uint rays, __global const uchar* solid,
                                 __global const uchar* clearance, __global const int* occluders,
                                 __global const float4* planes, int nx, int ny, int nz, __global const int2* surface_at,
                                 __global const float4* normals, __global int* hit_cells, __global int* hits) {
  const uint s = (uint)get_global_id(0);
  const uint r = (uint)get_global_id(1);
  if (s >= count || active[s] == 0) return;
  const float3 d = surface_ray_direction(frames, s, local_dirs[r].xyz);
  const size_t ray = (size_t)s * rays + r;
  const long2 hit = march_first_hit(solid, clearance, occluders, planes, nx, ny, nz, frames[4 * (size_t)s].xyz, d);
  hit_cells[ray] = (int)hit.x;
  hits[ray] = surface_taken_at_hit(surface_at, normals, hit.x, hit.y, d);
}

// One work-item per (probe p, ray r), from the probe cell's centre along dirs[r].
__kernel void trace_probe_rays(__global const int* probe_cells, uint count, __global const float4* dirs, uint rays,
                               __global const uchar* solid, __global const uchar* clearance,
                               __global const int* occluders, __global const float4* planes, int nx, int ny, int nz,
                               __global const int2* surface_at, __global const float4* normals, __global int* hit_cells,
                               __global int* hits) {
  const uint p = (uint)get_global_id(0);
  const uint r = (uint)get_global_id(1);
  if (p >= count || probe_cells[p] < 0) return;
  const float3 start = probe_ray_start(probe_cells[p], nx, ny);
  const float3 d = dirs[r].xyz;
  const size_t ray = (size_t)p * rays + r;
  const long2 hit = march_first_hit(solid, clearance, occluders, planes, nx, ny, nz, start, d);
  hit_cells[ray] = (int)hit.x;
  hits[ray] = surface_taken_at_hit(surface_at, normals, hit.x, hit.y, d);
}

// One work-item per listed ray (s * rays + r) of the surface rays: traced again after a change of geometry.
__kernel void retrace_surface_rays(__global const uint* listed, uint listed_count, __global const float4* frames,
                                   __global const float4* local_dirs, uint rays, __global const uchar* solid,
                                   __global const uchar* clearance, __global const int* occluders,
                                   __global const float4* planes, int nx, int ny, int nz,
                                   __global const int2* surface_at, __global const float4* normals,
                                   __global int* hit_cells, __global int* hits) {
  const uint g = (uint)get_global_id(0);
  if (g >= listed_count) return;
  const uint ray = listed[g];
  const uint s = ray / rays;
  const float3 d = surface_ray_direction(frames, s, local_dirs[ray % rays].xyz);
  const long2 hit = march_first_hit(solid, clearance, occluders, planes, nx, ny, nz, frames[4 * (size_t)s].xyz, d);
  hit_cells[ray] = (int)hit.x;
  hits[ray] = surface_taken_at_hit(surface_at, normals, hit.x, hit.y, d);
}

// The same for listed probe rays (p * rays + r).
__kernel void retrace_probe_rays(__global const uint* listed, uint listed_count, __global const int* probe_cells,
                                 __global const float4* dirs, uint rays, __global const uchar* solid,
                                 __global const uchar* clearance, __global const int* occluders,
                                 __global const float4* planes, int nx, int ny, int nz, __global const int2* surface_at,
                                 __global const float4* normals, __global int* hit_cells, __global int* hits) {
  const uint g = (uint)get_global_id(0);
  if (g >= listed_count) return;
  const uint ray = listed[g];
  const float3 start = probe_ray_start(probe_cells[ray / rays], nx, ny);
  const float3 d = dirs[ray % rays].xyz;
  const long2 hit = march_first_hit(solid, clearance, occluders, planes, nx, ny, nz, start, d);
  hit_cells[ray] = (int)hit.x;
  hits[ray] = surface_taken_at_hit(surface_at, normals, hit.x, hit.y, d);
}

// Whether the ray from s along d, up to where it leaves cell `hit` (the whole ray for hit -1), meets one of the
// boxes (3 float4 per box: grid-space low and high corners, already widened by a margin far above the march's
// rounding, and their bounding sphere, a cell wider still). Then its march may meet a cell that changed, and it is
// traced again; a ray that meets none marches through the same cells to the same hit as before.
static bool ray_meets_box(float3 s, float3 d, int hit, int nx, int ny, float4 lo, float4 hi, float margin) {
  float t_far = INFINITY;
  if (hit >= 0) {
    const float3 c = probe_ray_start(hit, nx, ny) - (float3)(0.5f);
    const float sa[3] = {s.x, s.y, s.z};
    const float da[3] = {d.x, d.y, d.z};
    const float ca[3] = {c.x, c.y, c.z};
    for (int a = 0; a < 3; ++a) {
      if (fabs(da[a]) <= TINY_DIRECTION) continue;
      const float t0 = (ca[a] - margin - sa[a]) / da[a];
      const float t1 = (ca[a] + 1.0f + margin - sa[a]) / da[a];
      t_far = fmin(t_far, fmax(t0, t1));
    }
  }
  const float la[3] = {lo.x, lo.y, lo.z};
  const float ha[3] = {hi.x, hi.y, hi.z};
  const float sa[3] = {s.x, s.y, s.z};
  const float da[3] = {d.x, d.y, d.z};
  float t_in = 0.0f;
  float t_out = t_far;
  for (int a = 0; a < 3; ++a) {
    if (fabs(da[a]) <= TINY_DIRECTION) {
      if (sa[a] < la[a] || sa[a] > ha[a]) return false;
      continue;
    }
    const float t0 = (la[a] - sa[a]) / da[a];
    const float t1 = (ha[a] - sa[a]) / da[a];
    t_in = fmax(t_in, fmin(t0, t1));
    t_out = fmin(t_out, fmax(t0, t1));
    if (t_in > t_out) return false;
  }
  return true;
}

// At most this many changed boxes are tested ray by ray; more are merged by the host into their bounding box.
#define MAX_MARK_BOXES 8

// The cone a sphere (centre, radius) covers seen from `start`, in the frame (t1, t2, n): (unit axis, sin of the
// half-angle) and the half-angle's cosine; w above 1 where the start lies inside (every direction).
static void slot_cone(float4 sphere, float3 start, float3 t1, float3 t2, float3 n, float4* cone, float* cos_cone) {
  const float3 w = (float3)(sphere.x - start.x, sphere.y - start.y, sphere.z - start.z);
  const float ww = w.x * w.x + w.y * w.y + w.z * w.z;
  if (ww <= sphere.w * sphere.w) {
    *cone = (float4)(0.0f, 0.0f, 0.0f, 2.0f);
    *cos_cone = -1.0f;
    return;
  }
  const float length = sqrt(ww);
  const float3 u = w / length;
  const float sin_half = sphere.w / length;
  *cone = (float4)(dot(u, t1), dot(u, t2), dot(u, n), sin_half);
  *cos_cone = sqrt(fmax(0.0f, 1.0f - sin_half * sin_half));
}

// Whether a bucket's cone (unit axis and cos of its half-angle in `axis`, the half-angle's sine) overlaps a
// slot_cone. The two overlap when the angle between their axes is below the sum of their half-angles (with a
// hundredth of a radian to spare for rounding): cos(angle) >= cos(a + b) = cos a cos b - sin a sin b. Where the sum
// exceeds pi (its sine is negative) every angle qualifies.
static bool cones_overlap(float4 axis, float sin_axis, float4 cone, float cos_cone) {
  if (cone.w > 1.0f) return true;
  const float c = axis.x * cone.x + axis.y * cone.y + axis.z * cone.z;
  const float limit = cos_cone * axis.w - cone.w * sin_axis;
  const float sine_of_sum = cone.w * axis.w + cos_cone * sin_axis;
  return sine_of_sum < 0.01f || c >= limit - 0.01f;
}

// Lists the rays of one slot to trace again: all of them with retrace_all, else those that can meet a changed box.
// The rays' directions are grouped into buckets, each with a bounding cone (buckets: per bucket (axis, cos of its
// half-angle) and (first, count) into `order`, the ray numbers bucket by bucket); `to_local` turns a world direction
// into the rays' own frame (the surface cell's t1, t2, n; none for probes). Per box, seen from the slot's start,
// its bounding sphere covers a cone; a bucket whose cone stays clear of it holds no ray that can meet the box, and
// only the rays of the other buckets are tested: first the sphere (a dot product), then the box itself. After the
// boxes' 3 float4 each, one more: the sphere around all of them.
static void mark_slot(float3 start, bool retrace_all, uint first_ray, uint rays, __global const float4* dirs,
                      __global const float4* frames, uint frame_slot, bool turned, __global const float4* buckets,
                      uint bucket_count, __global const int* order, __global const int* hit_cells,
                      __global const float4* boxes, uint box_count, float margin, int nx, int ny, __global uint* listed,
                      uint listed_capacity, __global uint* listed_count) {
  if (retrace_all) {
    const uint base = atomic_add(listed_count, rays);
    for (uint r = 0; r < rays; ++r) {
      if (base + r < listed_capacity) listed[base + r] = first_ray + r;
    }
    return;
  }
  float3 t1 = (float3)(1.0f, 0.0f, 0.0f), t2 = (float3)(0.0f, 1.0f, 0.0f), n = (float3)(0.0f, 0.0f, 1.0f);
  if (turned) {
    t1 = frames[4 * (size_t)frame_slot + 1].xyz;
    t2 = frames[4 * (size_t)frame_slot + 2].xyz;
    n = frames[4 * (size_t)frame_slot + 3].xyz;
  }
  float4 v[MAX_MARK_BOXES];     // (centre - start, |centre - start|^2)
  float rr[MAX_MARK_BOXES];     // radius^2
  float4 cone[MAX_MARK_BOXES];  // (unit axis towards the centre in the rays' frame, sin of the half-angle); w > 1: all
  float cos_cone[MAX_MARK_BOXES];
  const uint count = min(box_count, (uint)MAX_MARK_BOXES);
  for (uint b = 0; b < count; ++b) {
    const float4 sphere = boxes[3 * (size_t)b + 2];
    const float3 w = (float3)(sphere.x - start.x, sphere.y - start.y, sphere.z - start.z);
    rr[b] = sphere.w * sphere.w;
    v[b] = (float4)(w, w.x * w.x + w.y * w.y + w.z * w.z);
    slot_cone(sphere, start, t1, t2, n, &cone[b], &cos_cone[b]);
  }
  // The sphere around every box (after the boxes' entries), for a first test per bucket: a bucket clear of its
  // cone is clear of every box's.
  float4 all_cone;
  float all_cos;
  slot_cone(boxes[3 * (size_t)count], start, t1, t2, n, &all_cone, &all_cos);
  for (uint k = 0; k < bucket_count; ++k) {
    const float4 axis = buckets[2 * (size_t)k];       // (unit axis, cos of the bucket's half-angle)
    const float4 range = buckets[2 * (size_t)k + 1];  // (first, count, sin of the half-angle, 0)
    if (!cones_overlap(axis, range.z, all_cone, all_cos)) continue;
    bool overlaps = false;  // (not `any`: an OpenCL built-in)
    for (uint b = 0; b < count && !overlaps; ++b) overlaps = cones_overlap(axis, range.z, cone[b], cos_cone[b]);
    if (!overlaps) continue;
    const uint first = (uint)range.x;
    const uint last = first + (uint)range.y;
    for (uint q = first; q < last; ++q) {
      const uint r = (uint)order[q];
      const float3 d = turned ? surface_ray_direction(frames, frame_slot, dirs[r].xyz) : dirs[r].xyz;
      const float dd = d.x * d.x + d.y * d.y + d.z * d.z;
      bool meets = false;
      for (uint b = 0; b < count && !meets; ++b) {
        const float along = d.x * v[b].x + d.y * v[b].y + d.z * v[b].z;
        const bool near = v[b].w <= rr[b] || (along > 0.0f && v[b].w * dd - along * along <= rr[b] * dd);
        meets = near && ray_meets_box(start, d, hit_cells[first_ray + r], nx, ny, boxes[3 * (size_t)b],
                                      boxes[3 * (size_t)b + 1], margin);
      }
      if (meets) {
        const uint at = atomic_inc(listed_count);
        if (at < listed_capacity) listed[at] = first_ray + r;
      }
    }
  }
}

// One work-item per surface slot after a change of geometry: lists the rays to trace again (listed_count counts
// them; at most listed_capacity are written, and the host traces every ray when more are counted): every ray of a
// slot whose surface cell is new or starts or turns differently (retrace_all), and every ray whose march up to its
// hit cell meets one of the changed boxes (where solidity or the surface cells changed). Every other ray keeps its
// entry. A work-item loops over its slot's rays (at most 4096, well within llvmpipe's limit).
__kernel void mark_surface_rays(__global const float4* frames, __global const uchar* active,
                                __global const uchar* retrace_all, uint count, __global const float4* local_dirs,
                                uint rays, __global const float4* buckets, uint bucket_count, __global const int* order,
                                __global const int* hit_cells, __global const float4* boxes, uint box_count,
                                float margin, int nx, int ny, __global uint* listed, uint listed_capacity,
                                __global uint* listed_count) {
  const uint s = (uint)get_global_id(0);
  if (s >= count || active[s] == 0) return;
  mark_slot(frames[4 * (size_t)s].xyz, retrace_all[s] != 0, s * rays, rays, local_dirs, frames, s, true, buckets,
            bucket_count, order, hit_cells, boxes, box_count, margin, nx, ny, listed, listed_capacity, listed_count);
}

// The same for the probe slots: retrace_all[p] for a probe new in its cell; its rays go along dirs.
__kernel void mark_probe_rays(__global const int* probe_cells, __global const uchar* retrace_all, uint count,
                              __global const float4* dirs, uint rays, __global const float4* buckets, uint bucket_count,
                              __global const int* order, __global const int* hit_cells, __global const float4* boxes,
                              uint box_count, float margin, int nx, int ny, __global uint* listed, uint listed_capacity,
                              __global uint* listed_count) {
  const uint p = (uint)get_global_id(0);
  if (p >= count || probe_cells[p] < 0) return;
  mark_slot(probe_ray_start(probe_cells[p], nx, ny), retrace_all[p] != 0, p * rays, rays, dirs, dirs, 0, false, buckets,
            bucket_count, order, hit_cells, boxes, box_count, margin, nx, ny, listed, listed_capacity, listed_count);
}

// One work-item per surface slot: incident = (sum over rays of the radiosity met, in ray order) x inv_rays;
// radiosity_out = albedo x (direct + incident).
__kernel void bounce(__global const int* hits, uint rays, float inv_rays, uint count, __global const uchar* active,
                     __global const float4* radiosity_in, __global const float4* direct, __global const float4* albedo,
                     __global float4* incident, __global float4* radiosity_out) {
  const uint s = (uint)get_global_id(0);
  if (s >= count) return;
  if (active[s] == 0) {  // a free slot: no ray takes it
    incident[s] = (float4)(0.0f);
    radiosity_out[s] = (float4)(0.0f);
    return;
  }
  float3 sum = (float3)(0.0f);
  for (uint r = 0; r < rays; ++r) {
    const int h = hits[(size_t)s * rays + r];
    if (h < 0) continue;
    const float4 b = radiosity_in[h];
    sum = (float3)(sum.x + b.x, sum.y + b.y, sum.z + b.z);
  }
  const float3 e = (float3)(sum.x * inv_rays, sum.y * inv_rays, sum.z * inv_rays);
  const float4 d = direct[s];
  const float4 a = albedo[s];
  incident[s] = (float4)(e, 0.0f);
  radiosity_out[s] = (float4)(a.x * (d.x + e.x), a.y * (d.y + e.y), a.z * (d.z + e.z), 0.0f);
}

// One work-item per probe: c0 = (sum of B) x inv_rays, c1 = (sum of B w) x two_inv_rays, per channel.
__kernel void project_probes(__global const int* probe_cells, uint count, __global const int* hits, uint rays,
                             __global const float4* dirs, float inv_rays, float two_inv_rays,
                             __global const float4* radiosity, uint cell_count, __global field_t* field) {
  const uint p = (uint)get_global_id(0);
  if (p >= count || probe_cells[p] < 0) return;
  float3 s0 = (float3)(0.0f);
  float3 sr = (float3)(0.0f);
  float3 sg = (float3)(0.0f);
  float3 sb = (float3)(0.0f);
  for (uint r = 0; r < rays; ++r) {
    const int h = hits[(size_t)p * rays + r];
    if (h < 0) continue;
    const float4 b = radiosity[h];
    const float3 w = dirs[r].xyz;
    s0 = (float3)(s0.x + b.x, s0.y + b.y, s0.z + b.z);
    sr = (float3)(sr.x + b.x * w.x, sr.y + b.x * w.y, sr.z + b.x * w.z);
    sg = (float3)(sg.x + b.y * w.x, sg.y + b.y * w.y, sg.z + b.y * w.z);
    sb = (float3)(sb.x + b.z * w.x, sb.y + b.z * w.y, sb.z + b.z * w.z);
  }
  const size_t c = (size_t)probe_cells[p];
  store_field(field, c, (float4)(s0.x * inv_rays, sr.x * two_inv_rays, sr.y * two_inv_rays, sr.z * two_inv_rays));
  store_field(field, (size_t)cell_count + c,
              (float4)(s0.y * inv_rays, sg.x * two_inv_rays, sg.y * two_inv_rays, sg.z * two_inv_rays));
  store_field(field, 2 * (size_t)cell_count + c,
              (float4)(s0.z * inv_rays, sb.x * two_inv_rays, sb.y * two_inv_rays, sb.z * two_inv_rays));
}

// The lattice box of coordinate x along one axis: corners a0 (the multiple of stride at or below x) and a1 (the
// next, at most n - 1), and x's fraction between them.
static int lattice_low(int x, int stride) { return (x / stride) * stride; }
static int lattice_high(int a0, int stride, int n) { return min(a0 + stride, n - 1); }
static float lattice_fraction(int x, int a0, int a1) { return a1 > a0 ? (float)(x - a0) / (float)(a1 - a0) : 0.0f; }

// One work-item per fill cell: the trilinear interpolation of the probes (probe_of >= 0) at its lattice box's
// corners, in the order z, y, x from low to high, weights renormalised; 0 where no corner is a probe.
__kernel void fill_cells(__global const int* fill, uint count, __global const int* probe_of, int stride, int nx, int ny,
                         int nz, uint cell_count, __global field_t* field) {
  const uint f = (uint)get_global_id(0);
  if (f >= count) return;
  const int c = fill[f];
  const int i = c % nx;
  const int j = (c / nx) % ny;
  const int k = c / (nx * ny);
  const int x0 = lattice_low(i, stride), y0 = lattice_low(j, stride), z0 = lattice_low(k, stride);
  const int x1 = lattice_high(x0, stride, nx), y1 = lattice_high(y0, stride, ny), z1 = lattice_high(z0, stride, nz);
  const float tx = lattice_fraction(i, x0, x1), ty = lattice_fraction(j, y0, y1), tz = lattice_fraction(k, z0, z1);
  float4 r = (float4)(0.0f), g = (float4)(0.0f), b = (float4)(0.0f);
  float weight = 0.0f;
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        const int cx = dx ? x1 : x0, cy = dy ? y1 : y0, cz = dz ? z1 : z0;
        const size_t corner = (size_t)cx + (size_t)nx * ((size_t)cy + (size_t)ny * (size_t)cz);
        if (probe_of[corner] < 0) continue;
        const float w = (dx ? tx : 1.0f - tx) * (dy ? ty : 1.0f - ty) * (dz ? tz : 1.0f - tz);
        if (!(w > 0.0f)) continue;
        r += load_field(field, corner) * w;
        g += load_field(field, (size_t)cell_count + corner) * w;
        b += load_field(field, 2 * (size_t)cell_count + corner) * w;
        weight += w;
      }
    }
  }
  if (weight > 0.0f) {
    r /= weight;
    g /= weight;
    b /= weight;
  }
  store_field(field, (size_t)c, r);
  store_field(field, (size_t)cell_count + c, g);
  store_field(field, 2 * (size_t)cell_count + c, b);
}

// Lights model: kernels/direct.cl built with -DLIGHT_FIELD writes the chunks' partial sums (3 float4 per open
// cell and chunk); this sums them in chunk order into the field.
__kernel void sum_light_chunks(__global const float4* partial, __global const int* open_cells, uint count, uint chunks,
                               uint cell_count, __global field_t* field) {
  const uint o = (uint)get_global_id(0);
  if (o >= count) return;
  float4 r = partial[3 * (size_t)o];
  float4 g = partial[3 * (size_t)o + 1];
  float4 b = partial[3 * (size_t)o + 2];
  for (uint ch = 1; ch < chunks; ++ch) {
    const size_t at = 3 * ((size_t)ch * count + o);
    r += partial[at];
    g += partial[at + 1];
    b += partial[at + 2];
  }
  const size_t c = (size_t)open_cells[o];
  store_field(field, c, r);
  store_field(field, (size_t)cell_count + c, g);
  store_field(field, 2 * (size_t)cell_count + c, b);
}

// One work-item per cell: a solid cell's surface cells (its slot-table entry: up to two sides, own or borrowed) leave
// their incident light and normals in its field entry, the surface records (irvol/gather.hpp): plane R (I0.rgb,
// I1.r), G (I1.gb, n0.xy), B (n0.z, n1.xyz); zero where a side is absent. Open cells are the probes' and fills'.
__kernel void surface_records(__global const int2* surface_at, __global const uchar* solid, uint cell_count,
                              __global const float4* normals, __global const float4* incident,
                              __global field_t* field) {
  const uint c = (uint)get_global_id(0);
  if (c >= cell_count || solid[c] == 0) return;
  const int2 sc = surface_at[c];
  float3 i0 = (float3)(0.0f), n0 = (float3)(0.0f), i1 = (float3)(0.0f), n1 = (float3)(0.0f);
  if (sc.x >= 0) {
    i0 = incident[sc.x].xyz;
    n0 = normals[sc.x].xyz;
  }
  if (sc.y >= 0) {
    i1 = incident[sc.y].xyz;
    n1 = normals[sc.y].xyz;
  }
  store_field(field, (size_t)c, (float4)(i0.x, i0.y, i0.z, i1.x));
  store_field(field, (size_t)cell_count + c, (float4)(i1.y, i1.z, n0.x, n0.y));
  store_field(field, 2 * (size_t)cell_count + c, (float4)(n0.z, n1.x, n1.y, n1.z));
}

// max(0, d) to the power RECORD_FACING_POWER (irvol/gather.hpp's kSurfaceRecordFacingPower), by repeated
// products in a fixed order (the reference's order).
static float facing_weight(float d) {
  const float w = fmax(d, 0.0f);
  float r = 1.0f;
  for (int k = 0; k < RECORD_FACING_POWER; ++k) r *= w;
  return r;
}

// The lookup of gather_reference.cpp's reference_gather_lookup, term for term: on surfaces the surface records of the
// solid cells among the 8 around p, weighted trilinearly and by facing_weight of their normals; the SH field's
// lookup at p + n * offset beside them with weight RECORD_FIELD_WEIGHT. points: grid space; normals: unit.
__kernel void directional_lookup(__global const field_t* field, uint cell_count, __global const uchar* solid, int nx,
                                 int ny, int nz, __global const float4* points, __global const float4* normals,
                                 float offset, uint count, __global float4* out) {
  const uint q = (uint)get_global_id(0);
  if (q >= count) return;
  const float3 p = points[q].xyz;
  const float3 n = normals[q].xyz;
  const float3 g = (float3)(p.x + n.x * offset, p.y + n.y * offset, p.z + n.z * offset);
  const float3 u = (float3)(g.x - 0.5f, g.y - 0.5f, g.z - 0.5f);
  const float3 base = floor(u);
  const float3 t = (float3)(u.x - base.x, u.y - base.y, u.z - base.z);
  const int3 lower = convert_int3(base);
  float4 fr = (float4)(0.0f), fg = (float4)(0.0f), fb = (float4)(0.0f);
  float4 ar = (float4)(0.0f), ag = (float4)(0.0f), ab = (float4)(0.0f);
  float front = 0.0f, open = 0.0f;
  // The surface records around p itself.
  const float3 us = (float3)(p.x - 0.5f, p.y - 0.5f, p.z - 0.5f);
  const float3 us_base = floor(us);
  const float3 ts = (float3)(us.x - us_base.x, us.y - us_base.y, us.z - us_base.z);
  const int3 us_lower = convert_int3(us_base);
  float3 record_sum = (float3)(0.0f);
  float record_weight = 0.0f;
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        const int cx = clamp(us_lower.x + dx, 0, nx - 1);
        const int cy = clamp(us_lower.y + dy, 0, ny - 1);
        const int cz = clamp(us_lower.z + dz, 0, nz - 1);
        const size_t ci = (size_t)cx + (size_t)nx * ((size_t)cy + (size_t)ny * (size_t)cz);
        if (!solid[ci]) continue;
        const float w = (dx ? ts.x : 1.0f - ts.x) * (dy ? ts.y : 1.0f - ts.y) * (dz ? ts.z : 1.0f - ts.z);
        const float4 a = load_field(field, ci);
        const float4 b = load_field(field, (size_t)cell_count + ci);
        const float4 e = load_field(field, 2 * (size_t)cell_count + ci);
        const float w0 = w * facing_weight(b.z * n.x + b.w * n.y + e.x * n.z);
        const float w1 = w * facing_weight(e.y * n.x + e.z * n.y + e.w * n.z);
        record_sum = (float3)(record_sum.x + (w0 * a.x + w1 * a.w), record_sum.y + (w0 * a.y + w1 * b.x),
                              record_sum.z + (w0 * a.z + w1 * b.y));
        record_weight += w0 + w1;
      }
    }
  }
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        const int cx = clamp(lower.x + dx, 0, nx - 1);
        const int cy = clamp(lower.y + dy, 0, ny - 1);
        const int cz = clamp(lower.z + dz, 0, nz - 1);
        const size_t ci = (size_t)cx + (size_t)nx * ((size_t)cy + (size_t)ny * (size_t)cz);
        if (solid[ci]) continue;
        const float w = (dx ? t.x : 1.0f - t.x) * (dy ? t.y : 1.0f - t.y) * (dz ? t.z : 1.0f - t.z);
        const float4 vr = load_field(field, ci) * w;
        const float4 vg = load_field(field, (size_t)cell_count + ci) * w;
        const float4 vb = load_field(field, 2 * (size_t)cell_count + ci) * w;
        ar += vr;
        ag += vg;
        ab += vb;
        open += w;
        const float ahead =
            ((float)cx + 0.5f - p.x) * n.x + ((float)cy + 0.5f - p.y) * n.y + ((float)cz + 0.5f - p.z) * n.z;
        if (ahead > 0.0f) {
          fr += vr;
          fg += vg;
          fb += vb;
          front += w;
        }
      }
    }
  }
  float4 r = (float4)(0.0f), gg = (float4)(0.0f), b = (float4)(0.0f);
  if (front > 0.0f) {
    r = fr / front;
    gg = fg / front;
    b = fb / front;
  } else if (open > 0.0f) {
    r = ar / open;
    gg = ag / open;
    b = ab / open;
  }
  const float er = r.x + (r.y * n.x + r.z * n.y + r.w * n.z);
  const float eg = gg.x + (gg.y * n.x + gg.z * n.y + gg.w * n.z);
  const float eb = b.x + (b.y * n.x + b.z * n.y + b.w * n.z);
  const float total = record_weight + RECORD_FIELD_WEIGHT;
  out[q] = (float4)((record_sum.x + RECORD_FIELD_WEIGHT * fmax(er, 0.0f)) / total,
                    (record_sum.y + RECORD_FIELD_WEIGHT * fmax(eg, 0.0f)) / total,
                    (record_sum.z + RECORD_FIELD_WEIGHT * fmax(eb, 0.0f)) / total, 0.0f);
}
