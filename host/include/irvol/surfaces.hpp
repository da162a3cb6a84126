// Surface cells and the direct light they receive (docs/method.md section 10): the light sources of the volume's
// `surfaces` model, computed once per voxelization (the cells) and once per change of lights (the direct light).
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/device.hpp"
#include "irvol/grid.hpp"
#include "irvol/scene.hpp"

namespace irvol {

/// The solid cells that hold a surface facing open space: each solid cell with at least one open face neighbour
/// inside the grid and some exposed triangle area: the pieces inside its box, less the parts buried against an
/// opposite coplanar face, plus the strips of the same surface from the edge cells beside it that have no open
/// face (docs/method.md section 10). Arrays of one entry per surface cell, in ascending cell order; a cell holding a
/// double-sided surface with open space on both sides holds two surface cells, one per side, and a cell holding an
/// edge of two planar faces (occluder_planes 2 or 3, meeting at 10 degrees or more) one per face (two entries).
struct SurfaceCells {
  std::vector<std::int32_t> cells;  ///< linear cell index (GridSpec::index)
  /// Area-weighted mean of the linear base colour of the triangle pieces inside the cell (textures not decoded).
  std::vector<glm::vec3> albedo;
  /// Area-weighted mean emitted radiance of those pieces (Material::emission; 0 for non-emissive ones).
  std::vector<glm::vec3> emission;
  /// Unit outward normal: the area-weighted sum of the pieces' normals, each double-sided piece turned towards
  /// the cell's open face neighbours; where that sum vanishes, the mean direction of the open face neighbours.
  std::vector<glm::vec3> normal;
  /// World-space area-weighted centroid of the pieces: where the direct light is evaluated.
  std::vector<glm::vec3> position;
  /// World-space exposed area of the pieces the cell holds (each triangle clipped to its box).
  std::vector<float> area;
  /// 1 when more than half of the area is double-sided (then light from behind counts too).
  std::vector<std::uint8_t> double_sided;
  /// Bit f set when face neighbour f (docs/method.md section 3's order: -x, +x, -y, +y, -z, +z) is open.
  std::vector<std::uint8_t> open_faces;
  /// Which planes hold every piece, within 2e-4 cells, so that the gather's march may let a ray pass the cell in
  /// front of them: 1, the cell's own plane (through `position`, along `normal`); 2, a concave edge of two planar
  /// faces (`edge_normal`, `edge_position`: what lies behind either is solid); 3, a convex edge (behind both); 0,
  /// anything else (corners, curved or folded surfaces, opposite faces sharing a cell): the whole cell blocks.
  std::vector<std::uint8_t> occluder_planes;
  /// Per surface cell two entries: an edge's two faces' unit normals and world points (zero unless
  /// occluder_planes is 2 or 3).
  std::vector<glm::vec3> edge_normal;
  std::vector<glm::vec3> edge_position;

  std::size_t size() const { return cells.size(); }
  /// Appends entry `s` of `from` (every array).
  void append(const SurfaceCells& from, std::size_t s);
};

/// Finds the surface cells of a voxelized scene (`solid` as voxelize_reference gives it, fill_interior or not).
/// Plain C++, multithreaded; deterministic.
SurfaceCells find_surface_cells(const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid);

/// The surface cells of find_surface_cells whose cell lies in `region` (boxes that neither overlap nor touch, as
/// grown_and_merged leaves them), equal to those entries of the whole grid's: a surface cell depends only on the
/// solid cells within three cells of it and the triangles within a cell of it.
SurfaceCells find_surface_cells_in(const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                   const std::vector<CellBox>& region);

/// The surface cells after a change confined to `region` (every solid cell that changed, grown by three cells, and
/// every moved triangle's old and new candidate cells, grown by one): `previous`'s entries outside the region, and
/// the region's found again. Equal to find_surface_cells on the new solid mask.
struct SurfaceCellsUpdate {
  SurfaceCells cells;
  /// Per new surface cell, the previous one of the same cell and side (index into `previous`), or -1.
  std::vector<std::int32_t> previous;
  /// Surface cells that are new, gone, or whose values changed.
  std::size_t changed = 0;
};
SurfaceCellsUpdate update_surface_cells(const Scene& scene, const GridSpec& grid,
                                        const std::vector<std::uint8_t>& solid, const SurfaceCells& previous,
                                        const std::vector<CellBox>& region);

/// The lights that give direct light: the scene's punctual lights, then its emissive surfaces as emitter
/// lights (emitter_lights with pieces no larger than two cells or 1/32 of the scene's diagonal, whichever is
/// longer).
std::vector<Light> direct_lights(const Scene& scene, const GridSpec& grid);

/// Options of the direct light at surface cells.
struct DirectLightOptions {
  /// The ray towards a light starts this many cells in front of the surface (along its normal), so that the
  /// surface's own cells do not shadow it, or by half a cell more at a time (up to two more) until it starts in an
  /// open cell (edges and corners); an emitter's end of the ray is moved this far along its normal.
  float ray_offset_cells = 1.0f;
  /// A surface cell the ray passes blocks it only where the ray's piece inside the cell crosses the cell's plane
  /// (through its position, along its normal); solid cells without a surface always block. Undoes most of the
  /// conservative voxelization's fattening of occluders by up to a cell. False: every solid cell blocks.
  bool sub_cell_occluders = true;
};

/// The local directions of the rays of enclosed_share and the gather volume (irvol/gather.hpp): surface rays
/// cosine-distributed about +z (a Fibonacci spiral over the unit disk, lifted onto the hemisphere; a surface cell's
/// ray frame turns them about its normal), probe rays uniform over the sphere (a Fibonacci sphere). Deterministic.
std::vector<glm::vec3> cosine_ray_directions(int rays);
std::vector<glm::vec3> sphere_ray_directions(int rays);

/// Per surface cell, the share of the light it reflects that meets a surface rather than leaving the grid: the
/// fraction of `rays` cosine-distributed rays about its normal, from the same start as its direct light's rays,
/// that enter a solid cell before they leave the grid (the direct light's march with every solid cell blocking).
/// Radiosity's sum of the form factors from the surface: 1 in a closed room. Plain C++, multithreaded;
/// deterministic (the same directions, a Fibonacci spiral over the disk lifted to the hemisphere, for every cell).
std::vector<float> enclosed_share(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                  const SurfaceCells& surfaces, int rays = 128);

/// The same computation as OpenCL kernels (kernels/direct.cl) on a device. Uploads the solid grid and the surface
/// cells once; compute() uploads the lights and returns the direct irradiance per surface cell.
class DirectLight {
 public:
  DirectLight(Device device, const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces,
              const DirectLightOptions& options = {});
  ~DirectLight();
  DirectLight(DirectLight&&) noexcept;
  DirectLight& operator=(DirectLight&&) noexcept;

  /// Direct irradiance per surface cell (same order as SurfaceCells), matching reference_direct_light
  /// (irvol/reference.hpp).
  std::vector<glm::vec3> compute(const std::vector<Light>& lights);
  /// The direct irradiance at the listed surface cells alone (indices into the SurfaceCells), equal to those
  /// entries of compute(lights): after a change of geometry, the cells it can have changed.
  std::vector<glm::vec3> compute_at(const std::vector<Light>& lights, const std::vector<std::uint32_t>& cells);
  /// Whether surface cell s receives its direct light from the same position, normal, sidedness and ray start as
  /// surface cell t of `other` (then equal lights and an unchanged path give it the same light).
  bool same_cell(std::size_t s, const DirectLight& other, std::size_t t) const;
  /// Surface cell s's grid-space ray start (where its rays towards the lights begin).
  glm::vec3 ray_start(std::size_t s) const;
  /// Device seconds of the last compute()'s kernels (0 where the device gives no profiling times).
  double last_kernel_seconds() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
  /// compute() at the listed cells (all of them for null).
  std::vector<glm::vec3> compute_cells(const std::vector<Light>& lights, const std::vector<std::uint32_t>* cells);
};

}  // namespace irvol
