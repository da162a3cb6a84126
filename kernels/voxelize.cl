// Voxelization (docs/method.md section 2): one work-item per grid-space triangle marks every cell whose closed
// box overlaps it. This is host/src/voxelize/voxelize.cpp operation for operation (same candidate loop, same
// float operations in the same order), so the two masks agree byte for byte: change both or neither.
//
// Contraction into fused multiply-adds would change roundings; the host is compiled without it too.
#pragma OPENCL FP_CONTRACT OFF

static float min3(float a, float b, float c) {
  const float ab = a < b ? a : b;
  return ab < c ? ab : c;
}

static float max3(float a, float b, float c) {
  const float ab = a > b ? a : b;
  return ab > c ? ab : c;
}

// The projections p0..p2 lie strictly beyond the box's projected radius r on one side (a zero axis never
// separates: p = r = 0).
static bool separated(float p0, float p1, float p2, float r) {
  return min3(p0, p1, p2) > r || max3(p0, p1, p2) < -r;
}

// Separating-axis test (Akenine-Moller 2001) of the triangle v[0..2] with edges e[0..2] and normal n against
// the closed box centre +- half_size: box face normals, triangle normal, then edge x box axis for each edge.
static bool overlaps(const float3 v[3], const float3 e[3], float3 n, float3 centre, float half_size) {
  float3 w[3];
  for (int i = 0; i < 3; ++i) {
    w[i] = (float3)(v[i].x - centre.x, v[i].y - centre.y, v[i].z - centre.z);
  }
  if (separated(w[0].x, w[1].x, w[2].x, half_size)) return false;
  if (separated(w[0].y, w[1].y, w[2].y, half_size)) return false;
  if (separated(w[0].z, w[1].z, w[2].z, half_size)) return false;

  {
    const float r = half_size * fabs(n.x) + half_size * fabs(n.y) + half_size * fabs(n.z);
    float p[3];
    for (int i = 0; i < 3; ++i) p[i] = n.x * w[i].x + n.y * w[i].y + n.z * w[i].z;
    if (separated(p[0], p[1], p[2], r)) return false;
  }

  for (int k = 0; k < 3; ++k) {
    const float3 d = e[k];
    float p[3];
    const float rx = half_size * fabs(d.z) + half_size * fabs(d.y);
    for (int i = 0; i < 3; ++i) p[i] = d.z * w[i].y - d.y * w[i].z;
    if (separated(p[0], p[1], p[2], rx)) return false;

    const float ry = half_size * fabs(d.z) + half_size * fabs(d.x);
    for (int i = 0; i < 3; ++i) p[i] = d.x * w[i].z - d.z * w[i].x;
    if (separated(p[0], p[1], p[2], ry)) return false;

    const float rz = half_size * fabs(d.y) + half_size * fabs(d.x);
    for (int i = 0; i < 3; ++i) p[i] = d.y * w[i].x - d.x * w[i].y;
    if (separated(p[0], p[1], p[2], rz)) return false;
  }
  return true;
}

// Candidate cells [first, last] of one axis: cells are closed, so a coordinate on the plane x = i touches
// cells i-1 and i; clamped in float before conversion. False when empty.
static bool candidate_range(float lo, float hi, int n, int* first, int* last) {
  float first_f = ceil(lo) - 1.0f;
  float last_f = floor(hi);
  first_f = first_f > 0.0f ? first_f : 0.0f;
  const float top = (float)(n - 1);
  last_f = last_f < top ? last_f : top;
  if (first_f > last_f) return false;
  *first = (int)first_f;
  *last = (int)last_f;
  return true;
}

// triangles: 9 floats per triangle (three grid-space vertices). pieces: (triangle, piece) pairs; a work-item
// tests the candidate cells [piece * CANDIDATES_PER_ITEM, (piece + 1) * CANDIDATES_PER_ITEM) of its triangle's
// candidate box, counted x fastest. The bound on each work-item's loop is not only load balance: Mesa's llvmpipe
// ends a work-item's loops after 65535 iterations in all (docs/devices.md), and one triangle of a wall spans
// far more cells than that. solid: one byte per cell, x-fastest; several work-items may write 1 to the same
// byte, which is the only value ever written.
//
// box: the cells voxelized, [box_lo, box_hi] inclusive (the whole grid, or a region re-voxelized after a change);
// each triangle's candidate range is clamped to it, and solid holds the box's cells alone, x fastest.
__kernel void voxelize(__global const float* triangles, __global const uint2* pieces, ulong piece_count, int nx,
                       int ny, int nz, int4 box_lo, int4 box_hi, __global uchar* solid) {
  const size_t p = get_global_id(0);
  if (p >= piece_count) return;
  const uint2 piece = pieces[p];
  __global const float* f = triangles + 9 * (size_t)piece.x;
  float3 v[3];
  for (int i = 0; i < 3; ++i) v[i] = (float3)(f[3 * i], f[3 * i + 1], f[3 * i + 2]);
  for (int i = 0; i < 3; ++i) {
    if (!isfinite(v[i].x) || !isfinite(v[i].y) || !isfinite(v[i].z)) return;
  }

  int first_x, last_x, first_y, last_y, first_z, last_z;
  if (!candidate_range(min3(v[0].x, v[1].x, v[2].x), max3(v[0].x, v[1].x, v[2].x), nx, &first_x, &last_x)) return;
  if (!candidate_range(min3(v[0].y, v[1].y, v[2].y), max3(v[0].y, v[1].y, v[2].y), ny, &first_y, &last_y)) return;
  if (!candidate_range(min3(v[0].z, v[1].z, v[2].z), max3(v[0].z, v[1].z, v[2].z), nz, &first_z, &last_z)) return;
  first_x = max(first_x, box_lo.x);
  first_y = max(first_y, box_lo.y);
  first_z = max(first_z, box_lo.z);
  last_x = min(last_x, box_hi.x);
  last_y = min(last_y, box_hi.y);
  last_z = min(last_z, box_hi.z);
  if (first_x > last_x || first_y > last_y || first_z > last_z) return;
  const size_t box_nx = (size_t)(box_hi.x - box_lo.x + 1);
  const size_t box_ny = (size_t)(box_hi.y - box_lo.y + 1);

  // Edges from the untranslated vertices, and their cross product, exactly as the host prepares them.
  float3 e[3];
  e[0] = (float3)(v[1].x - v[0].x, v[1].y - v[0].y, v[1].z - v[0].z);
  e[1] = (float3)(v[2].x - v[1].x, v[2].y - v[1].y, v[2].z - v[1].z);
  e[2] = (float3)(v[0].x - v[2].x, v[0].y - v[2].y, v[0].z - v[2].z);
  const float3 n = (float3)(e[0].y * e[1].z - e[0].z * e[1].y, e[0].z * e[1].x - e[0].x * e[1].z,
                            e[0].x * e[1].y - e[0].y * e[1].x);

  // The piece's first candidate, then x fastest with carries into y and z.
  const ulong first = (ulong)piece.y * CANDIDATES_PER_ITEM;
  const ulong count_x = (ulong)(last_x - first_x + 1);
  const ulong row = first / count_x;
  int i = first_x + (int)(first % count_x);
  int j = first_y + (int)(row % (ulong)(last_y - first_y + 1));
  int k = first_z + (int)(row / (ulong)(last_y - first_y + 1));
  for (int step = 0; step < CANDIDATES_PER_ITEM && k <= last_z; ++step) {
    const size_t index =
        (size_t)(i - box_lo.x) + box_nx * ((size_t)(j - box_lo.y) + box_ny * (size_t)(k - box_lo.z));
    if (solid[index] == 0) {
      const float3 centre = (float3)((float)i + 0.5f, (float)j + 0.5f, (float)k + 0.5f);
      if (overlaps(v, e, n, centre, 0.5f)) solid[index] = 1;
    }
    if (++i > last_x) {
      i = first_x;
      if (++j > last_y) {
        j = first_y;
        ++k;
      }
    }
  }
}
