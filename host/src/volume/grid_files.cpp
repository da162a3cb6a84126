#include <filesystem>

#include "irvol/volume.hpp"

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

std::string Volume::grid_json(const VolumeRun& run, double total_seconds) const {
  const VolumeSetup& o = setup();
  const GridSpec& grid = this->grid();
  const Scene& scene = this->scene();
  std::size_t solid_cells = 0;
  for (std::uint8_t s : solid()) solid_cells += s;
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
  j["fillInterior"] = o.fill_interior;
  j["voxelizer"] = to_string(o.voxelizer);
  j["volume"] = to_string(engine());
  const SurfaceSources* sources = surfaces();
  if (const GatherVolume* d = gather()) {
    // The diffusion's parameters do not apply: the gather volume has its own (docs/method.md section 12).
    j["kernel"] = "directional";
    j["storage"] = to_string(d->options().storage);
    j["visibility"] = false;
    j["directional"] = {{"basis", gather_basis_description()},
                        {"coefficients", "directional.npy"},
                        {"lightNpy", "c0 per channel: the irradiance averaged over all normal directions"},
                        {"surfaceRays", d->options().surface_rays},
                        {"probeRays", d->options().probe_rays},
                        {"latticeStride", d->options().lattice_stride},
                        {"probes", d->probe_count()},
                        {"bounces", d->bounces_run()},
                        {"traceSeconds", d->trace_seconds()}};
  } else {
    const SimulationParams& params = diffusion()->params();
    j["kernel"] = to_string(params.kernel);
    j["neighbours"] = params.neighbours;
    j["preservation"] = params.preservation;
    j["preservationApplied"] = params.kernel != KernelKind::Blur;
    j["storage"] = to_string(params.storage);
    j["visibility"] = params.visibility;
    if (params.visibility) j["visibilityThreshold"] = params.visibility_threshold;
  }
  j["sources"] = to_string(o.sources);
  if (o.sources == SourceModel::Surfaces && engine() == Engine::Diffusion) {
    j["bounces"] = o.bounce.bounces;
    j["gathers"] = run.bounces.gathers;
    j["reachCells"] = reach_cells();
    const glm::vec3 k = sources->balance();
    j["balance"] = {k.x, k.y, k.z};
    j["rebalances"] = run.bounces.rebalances;
    j["balanced"] = run.bounces.balanced;
    j["firstBouncePower"] = sources->first_bounce_power();
    j["reflectedPower"] = sources->reflected_power();
    double area = 0.0;
    for (float a : sources->cells().area) area += a;
    j["surfaceArea"] = area;
  }
  if (sources) j["surfaceCells"] = sources->cells().size();
  j["updates"] = run.convergence.updates;
  if (run.tolerance > 0.0f) {
    j["convergence"] = {{"tolerance", run.tolerance},
                        {"maxUpdates", run.max_steps},
                        {"converged", run.convergence.converged},
                        {"lastChange", run.convergence.last_change}};
  }
  const std::vector<Light>& given = lights();
  nlohmann::json placed = nlohmann::json::array();
  if (const Simulation* sim = diffusion(); sim && engine() == Engine::Diffusion) {
    for (const LightPlacement& p : sim->light_placements()) {
      if (p.light < 0 || static_cast<std::size_t>(p.light) >= given.size()) {
        throw UsageError("grid.json: the simulation places light " + std::to_string(p.light) + " but " +
                         scene.name + " has " + std::to_string(given.size()) + " lights");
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
      placed.push_back(l);
    }
  } else {
    // The gather places no light in a cell: its field holds them all.
    for (std::size_t i = 0; i < given.size(); ++i) {
      nlohmann::json l = {{"index", i},
                          {"name", given[i].name},
                          {"type", to_string(given[i].type)},
                          {"position", vec_json(given[i].position)},
                          {"color", vec_json(given[i].color)}};
      add_light_shape(l, given[i]);
      placed.push_back(l);
    }
  }
  j["lights"] = placed;
  const DeviceInfo& info = device_info();
  j["device"] = {{"name", info.name},
                 {"platform", info.platform_name},
                 {"type", info.type},
                 {"driver", info.driver_version},
                 {"index", std::to_string(info.platform_index) + "." + std::to_string(info.device_index)}};
  j["timings"] = {{"totalSeconds", total_seconds},
                  {"voxelizeSeconds", voxelize_seconds()},
                  {"simulateSeconds", run.seconds},
                  {"cellUpdatesPerSecond", run.cell_updates_per_second}};
  return j.dump(2) + "\n";
}

void Volume::write_grid_files(const std::string& directory, const VolumeRun& run, double total_seconds) const {
  const std::filesystem::path dir(directory);
  const GridSpec& grid = this->grid();
  const auto nx = static_cast<std::size_t>(grid.dims.x);
  const auto ny = static_cast<std::size_t>(grid.dims.y);
  const auto nz = static_cast<std::size_t>(grid.dims.z);
  const std::vector<float> light = mean_irradiance();
  // grid.json last: a reader that finds it finds the arrays it describes.
  write_file_atomic(dir / "light.npy", npy_bytes(light, {nz, ny, nx, 3}));
  write_file_atomic(dir / "solid.npy", npy_bytes(solid(), {nz, ny, nx}));
  const Simulation* sim = engine() == Engine::Diffusion ? diffusion() : nullptr;
  if (sim && sim->params().visibility) {
    write_file_atomic(dir / "visibility.npy", npy_bytes(sim->download_visibility(), {nz, ny, nx}));
    write_file_atomic(dir / "nearest.npy", npy_bytes(sim->download_nearest(), {nz, ny, nx}));
  }
  if (engine() == Engine::Gather) {
    write_file_atomic(dir / "directional.npy", npy_bytes(gather()->download_field(), {nz, ny, nx, 3, 4}));
  }
  if (const SurfaceSources* sources = surfaces()) {
    const SurfaceCells& cells = sources->cells();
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
    write_file_atomic(dir / "direct.npy", per_cell(sources->direct()));
    write_file_atomic(dir / "normal.npy", per_cell(cells.normal));
  }
  write_file_atomic(dir / "grid.json", grid_json(run, total_seconds));
}

}  // namespace irvol
