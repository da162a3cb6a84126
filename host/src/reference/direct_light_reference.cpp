// The plain C++ reference of the direct light at surface cells (docs/method.md section 10): kernels/direct.cl
// operation for operation: the same ray starts and ends (direct_light_impl.hpp), the same march (march.hpp), the
// same float operations in the same order (no FMA contraction on either side), the same chunks of lights.
// Any change to the march or the sums here must be made there too.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/reference.hpp"
#include "irvol/scene.hpp"
#include "irvol/surfaces.hpp"
#include "surfaces/direct_light_impl.hpp"
#include "surfaces/march.hpp"

namespace irvol {
namespace {

using march::cell_index_of;
using march::check_solid;
using march::check_surfaces;
using march::Occluders;
using march::parallel_ranges;
using march::visible;

}  // namespace

std::vector<glm::vec3> reference_direct_light(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                              const SurfaceCells& surfaces, const std::vector<Light>& lights,
                                              const DirectLightOptions& options) {
  check_solid(grid, solid, "reference_direct_light");
  check_surfaces(surfaces, "reference_direct_light");
  const std::size_t count = surfaces.size();
  std::vector<glm::vec3> out(count, glm::vec3(0.0f));
  if (lights.empty()) return out;

  const float infinity = std::numeric_limits<float>::infinity();
  std::vector<glm::vec3> ends(lights.size());
  std::vector<std::int64_t> end_cells(lights.size());
  for (std::size_t l = 0; l < lights.size(); ++l) {
    ends[l] = direct::ray_end(grid, lights[l], options);
    end_cells[l] = lights[l].type == LightType::Directional ? -1 : cell_index_of(grid.dims, ends[l]);
  }
  const Occluders march(grid, solid, surfaces);
  const std::size_t chunk = static_cast<std::size_t>(direct::lights_per_chunk(grid.dims));
  parallel_ranges(count, [&](std::size_t first, std::size_t last) {
    for (std::size_t s = first; s < last; ++s) {
      const glm::vec3 start = direct::ray_start(grid, solid, surfaces, s, options);
      const glm::vec3& p = surfaces.position[s];
      const glm::vec3& n = surfaces.normal[s];
      const bool double_sided = surfaces.double_sided[s] != 0;
      glm::vec3 total(0.0f);
      for (std::size_t c0 = 0; c0 < lights.size(); c0 += chunk) {
        glm::vec3 partial(0.0f);
        const std::size_t c1 = std::min(lights.size(), c0 + chunk);
        for (std::size_t l = c0; l < c1; ++l) {
          const IncidentLight in = incident_light(lights[l], p);
          if (in.irradiance.x == 0.0f && in.irradiance.y == 0.0f && in.irradiance.z == 0.0f) continue;
          const float d = n.x * in.to_light.x + n.y * in.to_light.y + n.z * in.to_light.z;
          const float cosine = double_sided ? std::fabs(d) : (0.0f < d ? d : 0.0f);
          if (!(cosine > 0.0f)) continue;
          const bool directional = lights[l].type == LightType::Directional;
          const glm::vec3& e = ends[l];
          const glm::vec3 dir = directional ? e : glm::vec3(e.x - start.x, e.y - start.y, e.z - start.z);
          if (!visible(grid.dims, march.map.data(), march.planes, options.sub_cell_occluders, start, dir, end_cells[l],
                       directional ? infinity : 1.0f)) {
            continue;
          }
          partial = glm::vec3(partial.x + in.irradiance.x * cosine, partial.y + in.irradiance.y * cosine,
                              partial.z + in.irradiance.z * cosine);
        }
        total = c0 == 0 ? partial : glm::vec3(total.x + partial.x, total.y + partial.y, total.z + partial.z);
      }
      out[s] = total;
    }
  });
  return out;
}

}  // namespace irvol
