// The clearance field (host/src/surfaces/clearance.hpp, docs/method.md section 14): per cell the Chebyshev distance
// in cells to the nearest cell that is not open, at most CLEARANCE_MAX; 0 at a cell that is not open. Cells outside
// the grid count as open. The distance min over q of max(|dx|, |dy|, |dz|) is taken one axis at a time, in three
// passes: out = min over offsets |o| <= CLEARANCE_MAX inside the grid of max(|o|, in at o cells along the axis). The
// first pass reads the solid mask (nonzero: not open) as 0 or CLEARANCE_MAX.
//
// Defines from the host: CLEARANCE_MAX (clearance.hpp's kClearanceMax).

// One work-item per cell of the box lo .. lo + size - 1 (x fastest); the global size is rounded up: guard.
__kernel void clearance_pass(__global const uchar* in, __global uchar* out, int nx, int ny, int nz, int axis,
                             int from_mask, int lo_x, int lo_y, int lo_z, int size_x, int size_y, int size_z) {
  const uint g = (uint)get_global_id(0);
  if (g >= (uint)size_x * (uint)size_y * (uint)size_z) return;
  const int i = lo_x + (int)(g % (uint)size_x);
  const int j = lo_y + (int)((g / (uint)size_x) % (uint)size_y);
  const int k = lo_z + (int)(g / ((uint)size_x * (uint)size_y));
  const int n = axis == 0 ? nx : (axis == 1 ? ny : nz);
  const int at = axis == 0 ? i : (axis == 1 ? j : k);
  const long stride = axis == 0 ? 1 : (axis == 1 ? (long)nx : (long)nx * ny);
  const long c = i + (long)nx * (j + (long)ny * k);
  // Offsets in order of |o|: none at |o| >= best can lower it.
  const int v0 = in[c];
  int best = from_mask ? (v0 != 0 ? 0 : CLEARANCE_MAX) : v0;
  for (int o = 1; o < best; ++o) {
    if (at - o >= 0) {
      const int v = in[c - o * stride];
      best = min(best, max(o, from_mask ? (v != 0 ? 0 : CLEARANCE_MAX) : v));
    }
    if (at + o < n) {
      const int v = in[c + o * stride];
      best = min(best, max(o, from_mask ? (v != 0 ? 0 : CLEARANCE_MAX) : v));
    }
  }
  out[c] = (uchar)best;
}
