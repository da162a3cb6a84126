#include "irvol/grid_file.hpp"

#include <nlohmann/json.hpp>

#include "irvol/error.hpp"
#include "irvol/io.hpp"

namespace irvol {

namespace {

nlohmann::json vec_json(const glm::vec3& v) { return {v.x, v.y, v.z}; }
nlohmann::json ivec_json(const glm::ivec3& v) { return {v.x, v.y, v.z}; }

/// What a light's type needs beyond position and colour: a direction (spot, directional, emitter), the cone
/// (spot, radians) and a range (when limited; directional lights have none).
void add_light_shape(nlohmann::json& j, const Light& light) {
  if (light.type != LightType::Point) j["direction"] = vec_json(light.direction);
  if (light.type == LightType::Spot) {
    j["innerConeAngle"] = light.inner_cone;
    j["outerConeAngle"] = light.outer_cone;
  }
  if (light.range > 0.0f && light.type != LightType::Directional) j["range"] = light.range;
}

}  // namespace

std::string grid_json(const Scene& scene, const Simulation& sim, const GridRun& run) {
  const SimulationParams& params = sim.params();
  const GridSpec& grid = sim.grid();
  std::size_t solid_cells = 0;
  for (std::uint8_t s : sim.solid()) solid_cells += s;
  nlohmann::json j;
  j["format"] = "irvol-grid-1";
  j["scene"] = scene.name;
  j["triangles"] = scene.triangle_count();
  j["dims"] = ivec_json(grid.dims);
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) {
    rows.push_back(
        {grid.grid_to_world[0][r], grid.grid_to_world[1][r], grid.grid_to_world[2][r], grid.grid_to_world[3][r]});
  }
  j["gridToWorld"] = rows;
  j["cellSize"] = grid.cell_size;
  j["solidCells"] = solid_cells;
  j["fillInterior"] = run.fill_interior;
  j["voxelizer"] = run.voxelizer;
  if (run.directional) {
    // The diffusion's parameters do not apply: the directional volume has its own (docs/method.md section 12).
    const DirectionalVolume& d = *run.directional;
    j["kernel"] = "directional";
    j["storage"] = to_string(d.options().storage);
    j["visibility"] = false;
    j["directional"] = {{"basis", directional_basis_description()},
                        {"coefficients", "directional.npy"},
                        {"lightNpy", "c0 per channel: the irradiance averaged over all normal directions"},
                        {"surfaceRays", d.options().surface_rays},
                        {"probeRays", d.options().probe_rays},
                        {"latticeStride", d.options().lattice_stride},
                        {"probes", d.probe_count()},
                        {"bounces", d.bounces_run()},
                        {"traceSeconds", d.trace_seconds()}};
  } else {
    j["kernel"] = to_string(params.kernel);
    j["neighbours"] = params.neighbours;
    j["preservation"] = params.preservation;
    j["preservationApplied"] = params.kernel != KernelKind::Blur;
    j["storage"] = to_string(params.storage);
    j["visibility"] = params.visibility;
    if (params.visibility) j["visibilityThreshold"] = params.visibility_threshold;
  }
  j["sources"] = to_string(run.sources);
  if (run.sources == SourceModel::Surfaces && !run.directional) {
    j["bounces"] = run.bounces;
    j["gathers"] = run.gathers;
    j["reachCells"] = run.reach_cells;
    if (run.surfaces) {
      const glm::vec3 k = run.surfaces->balance();
      j["balance"] = {k.x, k.y, k.z};
      j["rebalances"] = run.rebalances;
      j["balanced"] = run.balanced;
      j["firstBouncePower"] = run.surfaces->first_bounce_power();
      j["reflectedPower"] = run.surfaces->reflected_power();
    }
    if (run.surfaces) {
      j["surfaceCells"] = run.surfaces->cells().size();
      double area = 0.0;
      for (float a : run.surfaces->cells().area) area += a;
      j["surfaceArea"] = area;
    }
  }
  j["updates"] = run.convergence.updates;
  if (run.tolerance > 0.0f) {
    j["convergence"] = {{"tolerance", run.tolerance},
                        {"maxUpdates", run.max_updates},
                        {"converged", run.convergence.converged},
                        {"lastChange", run.convergence.last_change}};
  }
  const std::vector<Light>& given = run.lights.empty() ? scene.lights : run.lights;
  nlohmann::json lights = nlohmann::json::array();
  for (const LightPlacement& p : sim.light_placements()) {
    if (run.directional) break;  // no light is placed in a cell: the field holds them all
    if (p.light < 0 || static_cast<std::size_t>(p.light) >= given.size()) {
      throw UsageError("grid.json: the simulation places light " + std::to_string(p.light) + " but " + scene.name +
                       " has " + std::to_string(given.size()) + " lights");
    }
    const Light& light = given[static_cast<std::size_t>(p.light)];
    nlohmann::json l = {{"index", p.light},
                        {"name", light.name},
                        {"type", to_string(light.type)},
                        {"position", vec_json(p.position)},
                        {"color", vec_json(p.color)},
                        {"injected", p.injected}};
    add_light_shape(l, light);
    l["cell"] = p.injected ? ivec_json(p.cell) : nlohmann::json(nullptr);
    if (!p.note.empty()) l["note"] = p.note;
    lights.push_back(l);
  }
  if (run.directional) {
    for (std::size_t i = 0; i < given.size(); ++i) {
      nlohmann::json l = {{"index", i},
                          {"name", given[i].name},
                          {"type", to_string(given[i].type)},
                          {"position", vec_json(given[i].position)},
                          {"color", vec_json(given[i].color)}};
      add_light_shape(l, given[i]);
      lights.push_back(l);
    }
    if (run.surfaces) j["surfaceCells"] = run.surfaces->cells().size();
  }
  j["lights"] = lights;
  const DeviceInfo& info = sim.device_info();
  j["device"] = {{"name", info.name},
                 {"platform", info.platform_name},
                 {"type", info.type},
                 {"driver", info.driver_version},
                 {"index", std::to_string(info.platform_index) + "." + std::to_string(info.device_index)}};
  j["timings"] = {{"totalSeconds", run.total_seconds},
                  {"voxelizeSeconds", run.voxelize_seconds},
                  {"simulateSeconds", run.simulate_seconds},
                  {"cellUpdatesPerSecond", run.cell_updates_per_second}};
  return j.dump(2) + "\n";
}

void write_grid_files(const std::filesystem::path& dir, const Scene& scene, const Simulation& sim,
                      const std::vector<float>& light, const GridRun& run) {
  const GridSpec& grid = sim.grid();
  const auto nx = static_cast<std::size_t>(grid.dims.x);
  const auto ny = static_cast<std::size_t>(grid.dims.y);
  const auto nz = static_cast<std::size_t>(grid.dims.z);
  if (light.size() != nx * ny * nz * 3) {
    throw UsageError("light.npy: " + std::to_string(light.size()) + " values for a grid of " +
                     std::to_string(nx * ny * nz) + " cells (three per cell expected)");
  }
  // grid.json last: a reader that finds it finds the arrays it describes.
  write_file_atomic(dir / "light.npy", npy_bytes(light, {nz, ny, nx, 3}));
  write_file_atomic(dir / "solid.npy", npy_bytes(sim.solid(), {nz, ny, nx}));
  if (sim.params().visibility) {
    write_file_atomic(dir / "visibility.npy", npy_bytes(sim.download_visibility(), {nz, ny, nx}));
    write_file_atomic(dir / "nearest.npy", npy_bytes(sim.download_nearest(), {nz, ny, nx}));
  }
  if (run.directional) {
    write_file_atomic(dir / "directional.npy",
                      npy_bytes(run.directional->download_field(), {nz, ny, nx, 3, 4}));
  }
  if (run.surfaces) {
    const SurfaceCells& cells = run.surfaces->cells();
    auto per_cell = [&](const std::vector<glm::vec3>& values) {
      std::vector<float> out(nx * ny * nz * 3, 0.0f);
      for (std::size_t s = 0; s < cells.size(); ++s) {
        // A cell holding both sides of a double-sided sheet gives its first side.
        if (s > 0 && cells.cells[s - 1] == cells.cells[s]) continue;
        const auto c = static_cast<std::size_t>(cells.cells[s]);
        out[3 * c] = values[s].x;
        out[3 * c + 1] = values[s].y;
        out[3 * c + 2] = values[s].z;
      }
      return npy_bytes(out, {nz, ny, nx, 3});
    };
    write_file_atomic(dir / "albedo.npy", per_cell(cells.albedo));
    write_file_atomic(dir / "direct.npy", per_cell(run.surfaces->direct()));
    write_file_atomic(dir / "normal.npy", per_cell(cells.normal));
  }
  write_file_atomic(dir / "grid.json", grid_json(scene, sim, run));
}

}  // namespace irvol
