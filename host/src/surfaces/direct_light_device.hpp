// What the direct light's kernels (kernels/direct.cl) and the gather's rays (kernels/gather.cl) read from the
// host, packed once, in one way: the lights and the surface cells' sub-cell planes (the occluder map beside them is
// occluder_map, direct_light_impl.hpp).
#pragma once
#include <cmath>
#include <cstdint>
#include <vector>

#include "cl/opencl.hpp"
#include "irvol/grid.hpp"
#include "irvol/scene.hpp"
#include "irvol/surfaces.hpp"
#include "surfaces/direct_light_impl.hpp"

namespace irvol::direct {

inline cl_float4 float4_of(const glm::vec3& v, float w = 0.0f) { return {{v.x, v.y, v.z, w}}; }

/// 5 float4 per light, as direct.cl's `light_at` reads them: (position, 0), (colour, type), (direction, range),
/// (cos outer cone, cos inner cone, 0, 0) with the host's libm cosines (incident_light's; the device's cos may
/// round differently), (the march's grid-space end, ray_end with `options`, 0).
inline std::vector<cl_float4> pack_lights(const GridSpec& grid, const std::vector<Light>& lights,
                                          const DirectLightOptions& options) {
  std::vector<cl_float4> packed;
  packed.reserve(5 * lights.size());
  for (const Light& l : lights) {
    const float cos_outer = std::cos(l.outer_cone);
    const float cos_inner = std::cos(l.inner_cone);
    packed.push_back(float4_of(l.position));
    packed.push_back(float4_of(l.color, static_cast<float>(static_cast<int>(l.type))));
    packed.push_back(float4_of(l.direction, l.range));
    packed.push_back({{cos_outer, cos_inner, 0.0f, 0.0f}});
    packed.push_back(float4_of(ray_end(grid, l, options)));
  }
  return packed;
}

/// 2 float4 per surface cell, as march.clh's sub-cell occluders read them: its shadow_plane's (unit normal, 0),
/// (grid-space point, 0).
inline std::vector<cl_float4> occluder_planes(const GridSpec& grid, const SurfaceCells& surfaces) {
  std::vector<cl_float4> planes;
  planes.reserve(2 * surfaces.size());
  for (std::size_t s = 0; s < surfaces.size(); ++s) {
    const ShadowPlane plane = shadow_plane(grid, surfaces, s);
    planes.push_back(float4_of(plane.normal));
    planes.push_back(float4_of(plane.point));
  }
  return planes;
}

}  // namespace irvol::direct
