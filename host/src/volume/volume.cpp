#include "irvol/volume.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "cl/clock.hpp"
#include "irvol/error.hpp"
#include "irvol/voxelize.hpp"
#include "voxelize/candidate_range.hpp"

namespace irvol {

namespace {

bool same_gather_options(const GatherOptions& a, const GatherOptions& b) {
  return a.surface_rays == b.surface_rays && a.probe_rays == b.probe_rays && a.lattice_stride == b.lattice_stride &&
         a.storage == b.storage && a.empty_space_skipping == b.empty_space_skipping;
}

/// Half storage clamps every value to its largest; says so once when a held light cell starts above it.
std::string half_clamping_note(const GridSpec& grid, const Simulation& simulation) {
  const float largest = StorageFormat::of(Storage::Half).largest_value;
  const Injection injection = injection_from(grid, simulation.light_placements());
  float brightest = 0.0f;
  std::size_t over = 0;
  for (const glm::vec3& c : injection.colors) {
    const float m = std::max({c.x, c.y, c.z});
    if (m > largest) ++over;
    brightest = std::max(brightest, m);
  }
  if (over == 0) return {};
  std::ostringstream note;
  note << "note: " << over << (over == 1 ? " light cell has" : " light cells have") << " a colour channel above "
       << largest << " (the brightest " << brightest << "), the largest half-precision value; --storage half clamps "
       << "it to " << largest << " (--storage float keeps it)";
  return note.str();
}

}  // namespace

std::string to_string(Engine engine) { return engine == Engine::Diffusion ? "diffusion" : "gather"; }

std::string to_string(Voxelizer voxelizer) { return voxelizer == Voxelizer::Cpu ? "cpu" : "device"; }

void VolumeSetup::validate() const {
  if (engine == Engine::Gather && diffusion.visibility) {
    throw UsageError("--visibility is an extension of the diffusion's kernels: the gather volume has its own "
                     "visibility (rays through the grid)");
  }
  if (engine == Engine::Diffusion && sources == SourceModel::Surfaces && diffusion.visibility) {
    throw UsageError("--visibility tracks the nearest light of held light cells: it needs --sources lights");
  }
  diffusion.validate();
  gather.validate();
}

struct Volume::State {
  Scene scene;
  Device device;
  VolumeSetup setup;
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  std::vector<glm::vec3> triangles;  ///< the scene's, in grid space (what was voxelized)
  std::vector<std::uint8_t> shell;   ///< with fill_interior: the mask before filling
  std::vector<Light> lights;    ///< punctual, then emitter pieces
  std::vector<Light> emitters;  ///< the emitter pieces alone
  std::vector<std::string> notes;
  double voxelize_seconds = 0.0;
  std::unique_ptr<SurfaceSources> surfaces;
  std::unique_ptr<GatherVolume> gather;
  std::unique_ptr<Simulation> diffusion;
  int gathers = 0;
  int updates_since_gather = 0;

  State(Scene s, Device d) : scene(std::move(s)), device(std::move(d)) {}

  bool needs_surfaces() const { return setup.engine == Engine::Gather || setup.sources == SourceModel::Surfaces; }
  float reach() const {
    return setup.bounce.reach_cells > 0.0f ? setup.bounce.reach_cells : default_reach_cells(grid);
  }
  /// About twice the grid's longest axis (light crosses the grid in one), in whole gather intervals.
  int bounce_updates() const {
    const int longest = std::max({grid.dims.x, grid.dims.y, grid.dims.z});
    const int interval = std::max(setup.bounce.gather_interval, 1);
    return interval * std::max(1, (2 * longest + interval - 1) / interval);
  }

  /// Builds what the setup's engine needs and has not been built yet.
  void build_engine() {
    if (needs_surfaces() && !surfaces) {
      surfaces = std::make_unique<SurfaceSources>(device, scene, grid, solid);
      if (surfaces->cells().size() == 0) {
        surfaces.reset();
        throw SceneError(scene.name + ": no surface cell: no solid cell of the grid faces open space");
      }
    }
    if (setup.engine == Engine::Gather) {
      // Built before the old one goes, so that a failure (a device too small) leaves the volume as it was.
      if (!gather || !same_gather_options(gather->options(), setup.gather)) {
        gather = std::make_unique<GatherVolume>(device, grid, solid, surfaces->cells(), setup.gather);
      }
    } else if (!diffusion) {
      diffusion = std::make_unique<Simulation>(device, grid, solid, setup.diffusion);
    } else {
      diffusion->set_params(setup.diffusion);
    }
  }

  /// Holds the current lights in the engine: the surfaces' direct light recomputed unless `direct_computed`
  /// (with `keep_indirect`, their last bounce light kept), the gather restarted from it or its lights' field made, the diffusion's held
  /// sources replaced (its light is kept: it carries on from the new sources).
  void hold_sources(bool keep_indirect, bool direct_computed = false) {
    if (needs_surfaces() && !direct_computed) surfaces->set_lights(lights, keep_indirect);
    if (setup.engine == Engine::Gather) {
      if (setup.sources == SourceModel::Surfaces) {
        gather->set_direct(surfaces->direct(), keep_indirect);
      } else {
        gather->set_lights(lights);
      }
    } else if (setup.sources == SourceModel::Surfaces) {
      surfaces->hold_in(*diffusion);
    } else {
      diffusion->set_lights(lights);
    }
  }

  /// Holds the sources again and starts the light from them.
  void restart() {
    gathers = 0;
    updates_since_gather = 0;
    hold_sources(false);
    if (setup.engine == Engine::Diffusion) diffusion->reset();
  }
};

Volume::Volume(Scene scene, Device device, const VolumeSetup& setup)
    : state_(std::make_unique<State>(std::move(scene), std::move(device))) {
  State& s = *state_;
  setup.validate();
  s.setup = setup;
  check_has_surface(s.scene);
  try {
    const Bounds bounds = setup.bounds ? *setup.bounds : s.scene.bounds();
    s.grid = setup.grid ? fit_grid_dims(bounds, *setup.grid) : fit_grid(bounds, setup.resolution);
  } catch (const UsageError& e) {
    throw SceneError(s.scene.name + ": cannot fit a grid to the scene: " + e.what());
  }
  // The diffusion's buffers are the least any engine allocates per cell: a grid they do not fit is refused
  // before voxelizing (the gather checks its own tables when it builds them).
  SimulationParams fits = setup.diffusion;
  if (setup.engine == Engine::Gather) fits.storage = setup.gather.storage;
  Simulation::check_fits(s.device, s.grid, fits);

  const auto voxelize_started = std::chrono::steady_clock::now();
  s.triangles = grid_space_triangles(s.scene, s.grid);
  s.solid = setup.voxelizer == Voxelizer::Device
                ? voxelize_box_on_device(s.device, s.triangles, s.grid.dims, whole_grid(s.grid.dims))
                : voxelize_box_reference(s.triangles, s.grid.dims, whole_grid(s.grid.dims));
  if (setup.fill_interior) {
    s.shell = s.solid;
    fill_interior(s.solid, s.grid.dims);
  }
  s.voxelize_seconds = seconds_since(voxelize_started);

  s.lights = direct_lights(s.scene, s.grid);
  if (s.lights.empty()) {
    throw SceneError(s.scene.name + ": the scene has no light: no punctual light and no emissive surface (--light "
                                    "adds one)");
  }
  for (const Light& l : s.lights) {
    if (l.type == LightType::Emitter) s.emitters.push_back(l);
  }
  s.build_engine();
  s.restart();

  if (s.setup.sources == SourceModel::Surfaces && s.surfaces->first_bounce_power() <= 0.0) {
    s.notes.push_back("warning: " + s.scene.name + ": no surface cell receives direct light from the " +
                      std::to_string(s.lights.size()) + " lights: the volume stays dark");
  }
  if (s.diffusion) {
    std::size_t held_emitters = 0;
    for (const LightPlacement& p : s.diffusion->light_placements()) {
      if (p.note.empty()) continue;
      // Emitter pieces sit on their surface, in solid cells: their notes would be one per piece.
      if (s.lights[static_cast<std::size_t>(p.light)].type == LightType::Emitter) {
        ++held_emitters;
        continue;
      }
      s.notes.push_back("light " + std::to_string(p.light) + ": " + p.note);
    }
    if (held_emitters > 0) {
      s.notes.push_back("note: " + std::to_string(held_emitters) + " of the emissive surfaces' " +
                        std::to_string(s.emitters.size()) +
                        " pieces lie in solid cells and are held in a neighbouring open cell (or nowhere)");
    }
    if (s.setup.diffusion.storage == Storage::Half) {
      const std::string note = half_clamping_note(s.grid, *s.diffusion);
      if (!note.empty()) s.notes.push_back(note);
    }
  }
}

Volume::~Volume() = default;
Volume::Volume(Volume&&) noexcept = default;
Volume& Volume::operator=(Volume&&) noexcept = default;

void Volume::reconfigure(const VolumeSetup& setup) {
  State& s = *state_;
  if (setup.resolution != s.setup.resolution || setup.grid != s.setup.grid ||
      setup.fill_interior != s.setup.fill_interior || setup.voxelizer != s.setup.voxelizer) {
    throw UsageError("a volume keeps its grid and voxelizer: another grid needs a new volume");
  }
  setup.validate();
  const VolumeSetup previous = s.setup;
  s.setup = setup;
  try {
    s.build_engine();
  } catch (...) {
    s.setup = previous;
    throw;
  }
  s.restart();
}

void Volume::set_diffusion_params(const SimulationParams& params) {
  State& s = *state_;
  VolumeSetup changed = s.setup;
  changed.diffusion = params;
  changed.validate();
  if (s.diffusion) s.diffusion->set_params(params);
  s.setup = changed;
}

const VolumeSetup& Volume::setup() const { return state_->setup; }
Engine Volume::engine() const { return state_->setup.engine; }
const Scene& Volume::scene() const { return state_->scene; }
const GridSpec& Volume::grid() const { return state_->grid; }
const std::vector<std::uint8_t>& Volume::solid() const { return state_->solid; }
const DeviceInfo& Volume::device_info() const { return state_->device.info(); }
const std::vector<Light>& Volume::lights() const { return state_->lights; }
const std::vector<std::string>& Volume::notes() const { return state_->notes; }
double Volume::voxelize_seconds() const { return state_->voxelize_seconds; }
int Volume::gathers() const { return state_->gathers; }

void Volume::set_lights(const std::vector<Light>& punctual, bool keep_indirect) {
  State& s = *state_;
  s.lights = punctual;
  s.lights.insert(s.lights.end(), s.emitters.begin(), s.emitters.end());
  // The bounce count starts again; the updates towards the next gather go on (a light that moves every frame
  // still gets its gathers).
  s.gathers = 0;
  s.hold_sources(keep_indirect);
}

namespace {

/// Bricks of this many cells along each axis are what a change voxelizes again.
constexpr int kBrickCells = 8;

/// The candidate cells of grid-space triangle t (three vertices at `v`), as the voxelizer visits them.
CellBox candidate_cells(const glm::vec3* v, const glm::ivec3& dims) {
  CellBox box;
  for (int axis = 0; axis < 3; ++axis) {
    const float lo = std::min({v[0][axis], v[1][axis], v[2][axis]});
    const float hi = std::max({v[0][axis], v[1][axis], v[2][axis]});
    if (!std::isfinite(lo) || !std::isfinite(hi)) return CellBox{};
    int first = 0, last = 0;
    if (!voxelize::candidate_range(lo, hi, dims[axis], first, last)) return CellBox{};
    box.lo[axis] = first;
    box.hi[axis] = last;
  }
  return box;
}

bool same_light(const Light& a, const Light& b) {
  return a.position == b.position && a.color == b.color && a.direction == b.direction && a.type == b.type &&
         a.range == b.range && a.inner_cone == b.inner_cone && a.outer_cone == b.outer_cone;
}

bool same_lights(const std::vector<Light>& a, const std::vector<Light>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t l = 0; l < a.size(); ++l) {
    if (!same_light(a[l], b[l])) return false;
  }
  return true;
}

}  // namespace

GeometryUpdate Volume::update_geometry(const Scene& posed) {
  State& s = *state_;
  const auto started = std::chrono::steady_clock::now();
  const Scene& scene = s.scene;
  if (posed.indices != scene.indices || posed.triangle_material != scene.triangle_material ||
      posed.materials.size() != scene.materials.size() || posed.positions.size() != scene.positions.size()) {
    throw UsageError(posed.name + ": the moved scene has " + std::to_string(posed.triangle_count()) + " triangles and " +
                     std::to_string(posed.materials.size()) + " materials, the volume's " +
                     std::to_string(scene.triangle_count()) + " and " + std::to_string(scene.materials.size()) +
                     ": only positions and lights may change (another scene needs a new volume)");
  }
  for (std::size_t m = 0; m < scene.materials.size(); ++m) {
    const Material& a = posed.materials[m];
    const Material& b = scene.materials[m];
    if (a.base_color != b.base_color || a.emission != b.emission || a.double_sided != b.double_sided) {
      throw UsageError(posed.name + ": material " + std::to_string(m) + " differs from the volume's: only positions "
                       "and lights may change");
    }
  }
  GeometryUpdate report;
  const glm::ivec3 dims = s.grid.dims;

  // The moved triangles, and the candidate cells they covered and cover.
  const auto voxel_started = std::chrono::steady_clock::now();
  std::vector<glm::vec3> triangles = grid_space_triangles(posed, s.grid);
  std::vector<CellBox> moved;
  for (std::size_t t = 0; t < triangles.size() / 3; ++t) {
    const glm::vec3* now = &triangles[3 * t];
    const glm::vec3* was = &s.triangles[3 * t];
    if (now[0] == was[0] && now[1] == was[1] && now[2] == was[2]) continue;
    ++report.triangles_moved;
    moved.push_back(candidate_cells(was, dims));
    moved.push_back(candidate_cells(now, dims));
  }
  const std::vector<CellBox> bricks = snapped_to_bricks(moved, kBrickCells, dims);
  report.cells_voxelized = cell_count(bricks);

  std::vector<std::uint8_t>& shell = s.setup.fill_interior ? s.shell : s.solid;
  std::vector<std::uint8_t> new_shell = shell;
  for (const CellBox& b : bricks) {
    const std::vector<std::uint8_t> cells = s.setup.voxelizer == Voxelizer::Device
                                                ? voxelize_box_on_device(s.device, triangles, dims, b)
                                                : voxelize_box_reference(triangles, dims, b);
    std::size_t n = 0;
    for (int k = b.lo.z; k <= b.hi.z; ++k) {
      for (int j = b.lo.y; j <= b.hi.y; ++j) {
        for (int i = b.lo.x; i <= b.hi.x; ++i) new_shell[s.grid.index(i, j, k)] = cells[n++];
      }
    }
  }
  std::vector<std::uint8_t> new_solid = new_shell;
  if (s.setup.fill_interior) fill_interior(new_solid, dims);
  // The changed cells, as a box per brick around those of the brick: without filling they lie in the bricks
  // voxelized again; filling can change cells anywhere.
  const std::vector<CellBox> scanned = s.setup.fill_interior ? std::vector<CellBox>{whole_grid(dims)} : bricks;
  const std::vector<CellBox> changed = changed_boxes(dims, kBrickCells, scanned, [&](std::size_t c) {
    if (new_solid[c] == s.solid[c]) return false;
    ++report.cells_changed;
    return true;
  });
  report.voxel_seconds = seconds_since(voxel_started);

  // The lights of the new pose: punctual lights that animations moved, emissive surfaces that moved.
  Scene next = posed;
  next.name = scene.name;
  std::vector<Light> lights = direct_lights(next, s.grid);
  report.lights_changed = !same_lights(lights, s.lights);
  if (report.triangles_moved == 0 && !report.lights_changed) {
    report.surface_cells = s.surfaces ? s.surfaces->cells().size() : 0;
    if (s.gather) report.rays = s.gather->last_update().rays;
    report.seconds = seconds_since(started);
    return report;
  }
  if (lights.empty()) {
    throw SceneError(posed.name + ": the moved scene has no light: no punctual light and no emissive surface");
  }

  // Engines the setup does not use are dropped rather than kept up to date.
  if (s.setup.engine != Engine::Gather) s.gather.reset();
  if (s.setup.engine != Engine::Diffusion) s.diffusion.reset();
  if (!s.needs_surfaces()) s.surfaces.reset();

  if (s.surfaces) {
    const auto surface_started = std::chrono::steady_clock::now();
    // A surface cell depends on the solid cells within three cells of it and the triangles within a cell of it.
    std::vector<CellBox> region = grown_and_merged(changed, 3, dims);
    const std::vector<CellBox> near_moved = grown_and_merged(moved, 1, dims);
    region.insert(region.end(), near_moved.begin(), near_moved.end());
    region = grown_and_merged(region, 0, dims);
    SurfaceCellsUpdate update = update_surface_cells(next, s.grid, new_solid, s.surfaces->cells(), region);
    if (update.cells.size() == 0) {
      throw SceneError(posed.name + ": no surface cell in the moved scene: no solid cell of the grid faces open space");
    }
    report.surface_cells = update.cells.size();
    report.surface_cells_changed = update.changed;
    report.surface_seconds = seconds_since(surface_started);
    const std::vector<std::int32_t> previous = update.previous;
    s.surfaces->update_geometry(new_solid, std::move(update), lights, region);
    report.direct_seconds = s.surfaces->direct_seconds();
    report.direct_cells = s.surfaces->last_direct_cells();
    if (s.gather) {
      const GatherUpdate rays = s.gather->update_geometry(new_solid, s.surfaces->cells(), previous, changed);
      report.rays = rays.rays;
      report.rays_traced = rays.rays_traced;
      report.ray_seconds = rays.seconds;
    }
  }
  if (s.diffusion) {
    const auto mask_started = std::chrono::steady_clock::now();
    s.diffusion->set_solid(new_solid);
    report.ray_seconds = seconds_since(mask_started);
  }
  s.solid = std::move(new_solid);
  if (s.setup.fill_interior) s.shell = std::move(new_shell);
  s.triangles = std::move(triangles);
  s.scene = std::move(next);
  s.lights = std::move(lights);
  s.emitters.clear();
  for (const Light& l : s.lights) {
    if (l.type == LightType::Emitter) s.emitters.push_back(l);
  }
  // The light carries on from what it was: the bounce light of the surface cells that stay, the diffusion's field.
  s.hold_sources(true, true);
  report.seconds = seconds_since(started);
  return report;
}

void Volume::restart() { state_->restart(); }

VolumeRun Volume::settle(float tolerance, int max_steps) {
  State& s = *state_;
  VolumeRun run;
  run.tolerance = tolerance;
  run.max_steps = max_steps;
  const auto started = std::chrono::steady_clock::now();
  if (s.setup.engine == Engine::Gather) {
    if (s.setup.sources == SourceModel::Surfaces) {
      run.convergence = s.gather->settle(tolerance, max_steps);
      s.gathers += run.convergence.updates;
      run.seconds = seconds_since(started);
    } else {
      // The lights' field is made when the lights are set.
      run.convergence.converged = true;
      run.seconds = s.gather->last_seconds();
    }
    return run;
  }
  Simulation& sim = *s.diffusion;
  if (s.setup.sources == SourceModel::Surfaces) {
    run.bounces = run_bounces(sim, *s.surfaces, s.setup.bounce, tolerance, max_steps);
    run.convergence = run.bounces.last;
    run.convergence.updates = run.bounces.updates;
    s.gathers += run.bounces.gathers;
  } else if (tolerance > 0.0f) {
    run.convergence = sim.run_until_converged(tolerance, max_steps);
  } else {
    sim.step(max_steps);
    run.convergence.updates = max_steps;
  }
  sim.finish();
  run.seconds = seconds_since(started);
  const double cells = static_cast<double>(s.grid.cell_count());
  run.cell_updates_per_second = run.seconds > 0.0 ? cells * run.convergence.updates / run.seconds : 0.0;
  return run;
}

VolumeRun Volume::advance(int steps) {
  State& s = *state_;
  VolumeRun run;
  run.max_steps = steps;
  const auto started = std::chrono::steady_clock::now();
  if (s.setup.engine == Engine::Gather) {
    if (s.setup.sources == SourceModel::Surfaces) {
      for (int b = 0; b < steps; ++b) {
        run.convergence.last_change = s.gather->bounce();
        ++run.convergence.updates;
        ++s.gathers;
      }
    }
    run.seconds = seconds_since(started);
    return run;
  }
  Simulation& sim = *s.diffusion;
  if (steps > 0) sim.step(steps);
  sim.finish();
  run.convergence.updates = steps;
  if (s.setup.sources == SourceModel::Surfaces && steps > 0) {
    s.updates_since_gather += steps;
    const int bounces = s.setup.bounce.bounces;
    const bool due = bounces == 0 || (s.gathers < bounces - 1 && s.updates_since_gather >= s.bounce_updates());
    if (due) {
      const auto gather_started = std::chrono::steady_clock::now();
      s.surfaces->gather(sim, s.setup.bounce.reach_cells);
      s.surfaces->hold_in(sim);
      ++s.gathers;
      run.bounces.gathers = 1;
      run.gather_seconds = seconds_since(gather_started);
      s.updates_since_gather = 0;
    }
  }
  run.seconds = seconds_since(started);
  const double cells = static_cast<double>(s.grid.cell_count());
  run.cell_updates_per_second = run.seconds > 0.0 ? cells * steps / run.seconds : 0.0;
  return run;
}

std::vector<glm::vec3> Volume::irradiance(const std::vector<glm::vec3>& points,
                                          const std::vector<glm::vec3>& normals) const {
  const State& s = *state_;
  if (s.setup.engine == Engine::Gather) return s.gather->lookup(points, normals);
  LookupOptions lookup;
  lookup.normal_aware = true;
  if (s.setup.sources == SourceModel::Lights) return s.diffusion->lookup(points, normals, lookup);
  // The surfaces model's volume is read at the reach points (docs/method.md section 11), as its gather reads it.
  lookup.normal_offset_cells = 0.0f;
  return s.diffusion->lookup(reach_points(s.grid, s.solid, points, normals, s.reach()), normals, lookup);
}

std::vector<glm::vec3> Volume::plain_irradiance(const std::vector<glm::vec3>& points,
                                                const std::vector<glm::vec3>& normals) const {
  const State& s = *state_;
  if (s.setup.engine == Engine::Gather) return s.gather->lookup(points, normals, 0.0f);
  return s.diffusion->lookup(points, {}, LookupOptions{});
}

std::vector<float> Volume::mean_irradiance() const {
  const State& s = *state_;
  return s.setup.engine == Engine::Gather ? s.gather->download_mean_irradiance() : s.diffusion->download_light();
}

float Volume::lookup_offset_cells() const {
  return state_->setup.engine == Engine::Gather ? kGatherLookupOffset : LookupOptions{}.normal_offset_cells;
}

float Volume::reach_cells() const {
  const State& s = *state_;
  return s.setup.engine == Engine::Diffusion && s.setup.sources == SourceModel::Surfaces ? s.reach() : 0.0f;
}

Simulation* Volume::diffusion() { return state_->diffusion.get(); }
const Simulation* Volume::diffusion() const { return state_->diffusion.get(); }
GatherVolume* Volume::gather() { return state_->gather.get(); }
const GatherVolume* Volume::gather() const { return state_->gather.get(); }
SurfaceSources* Volume::surfaces() { return state_->surfaces.get(); }
const SurfaceSources* Volume::surfaces() const { return state_->surfaces.get(); }

void Volume::adopt_diffusion(const std::function<std::unique_ptr<Simulation>(std::unique_ptr<Simulation>)>& adopt) {
  State& s = *state_;
  if (!s.diffusion) return;
  std::unique_ptr<Simulation> adopted = adopt(std::move(s.diffusion));
  if (!adopted) throw UsageError("volume: the adopted simulation is missing");
  s.diffusion = std::move(adopted);
  if (s.setup.sources == SourceModel::Surfaces) {
    s.surfaces->hold_in(*s.diffusion);
  } else {
    s.diffusion->set_lights(s.lights);
  }
}

std::string Volume::summary(const VolumeRun& run) const {
  const State& s = *state_;
  const GridSpec& grid = s.grid;
  std::ostringstream summary;
  summary << "irvol: " << s.scene.name << " on " << s.device.info().name << ": grid " << grid.dims.x << "x"
          << grid.dims.y << "x" << grid.dims.z << ", ";
  if (s.setup.engine == Engine::Gather) {
    const GatherVolume& d = *s.gather;
    summary << "gather volume, " << d.description() << " (" << d.surface_count() << " surface cells, ray tables in "
            << std::fixed << std::setprecision(3) << d.trace_seconds() << " s), sources "
            << to_string(s.setup.sources) << ": ";
    if (s.setup.sources == SourceModel::Surfaces) {
      summary << run.convergence.updates << " bounces, " << (run.convergence.converged ? "settled" : "not settled")
              << " at change " << std::defaultfloat << run.convergence.last_change;
      if (run.tolerance > 0.0f) summary << " (relative, tolerance " << run.tolerance << ")";
    } else {
      summary << "direct light of " << s.lights.size() << " lights";
    }
    summary << " in " << std::fixed << std::setprecision(3) << run.seconds << " s";
    return summary.str();
  }
  const SimulationParams& params = s.diffusion->params();
  summary << "diffusion, " << run.convergence.updates << " updates (" << to_string(params.kernel) << ", "
          << params.neighbours << " neighbours, f=" << params.preservation << ", " << to_string(params.storage);
  if (params.visibility) summary << ", visibility T=" << params.visibility_threshold;
  if (s.setup.sources == SourceModel::Surfaces) {
    const SurfaceSources& surfaces = *s.surfaces;
    summary << ", sources surfaces: " << surfaces.cells().size() << " surface cells, direct light of "
            << surfaces.light_count() << " lights in " << std::fixed << std::setprecision(3)
            << surfaces.direct_seconds() << std::defaultfloat << " s, ";
    if (s.setup.bounce.bounces > 0) {
      summary << run.bounces.bounces << (run.bounces.bounces == 1 ? " bounce" : " bounces");
    } else {
      summary << "all bounces (" << run.bounces.gathers << " gathers"
              << (run.bounces.converged ? ", settled)" : ", not settled)");
    }
    if (run.bounces.rebalances > 0) {
      const glm::vec3 k = run.bounces.balance;
      summary << ", balance " << std::setprecision(3) << k.x << "/" << k.y << "/" << k.z
              << (run.bounces.balanced ? "" : " (not settled)");
    } else if (s.setup.bounce.balance) {
      // The balance needs a settled volume (docs/method.md section 11).
      summary << (run.tolerance > 0.0f ? ", not balanced: not settled within --updates"
                                       : ", not balanced: needs --converge");
    }
  }
  if (run.tolerance > 0.0f) {
    summary << (run.convergence.converged ? ", converged" : ", not converged") << " at change "
            << run.convergence.last_change;
  }
  summary << ") in " << std::fixed << std::setprecision(3) << run.seconds << " s: " << std::scientific
          << std::setprecision(3) << run.cell_updates_per_second << " cell updates/s";
  return summary.str();
}

}  // namespace irvol
