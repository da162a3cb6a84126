// irvol-bench: how fast the dynamic irradiance volume runs on an OpenCL device, against the device's own
// bandwidth (a copy kernel over buffers the size of the light grid) and against CPU peers, in one run.
// See docs/performance.md for what each figure means.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "environment.hpp"
#include "irvol/copy_bandwidth.hpp"
#include "irvol/error.hpp"
#include "irvol/gather.hpp"
#include "irvol/io.hpp"
#include "irvol/reference.hpp"
#include "irvol/simulation.hpp"
#include "irvol/surfaces.hpp"
#include "irvol/volume.hpp"
#include "irvol/voxelize.hpp"
#include "openmp_peer.hpp"

namespace irvol::bench {
namespace {

using clock_type = std::chrono::steady_clock;

double seconds_since(clock_type::time_point t) { return std::chrono::duration<double>(clock_type::now() - t).count(); }

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

/// Progress on a terminal only: one line, rewritten.
class Progress {
 public:
  Progress(int total, std::string prefix)
      : total_(total), prefix_(std::move(prefix)), terminal_(::isatty(STDERR_FILENO) != 0) {}
  void step(const std::string& what) {
    ++done_;
    if (terminal_) std::fprintf(stderr, "\r\033[K%s[%d/%d] %s", prefix_.c_str(), done_, total_, what.c_str());
  }
  ~Progress() {
    if (terminal_) std::fprintf(stderr, "\r\033[K");
  }

 private:
  int total_;
  std::string prefix_;
  int done_ = 0;
  bool terminal_;
};

/// Bytes one cell update moves in the layout used: its light read and written once (neighbour reads are
/// assumed to hit in cache), its flag byte, and with visibility its V and nearest-light index read and written.
double bytes_per_cell_update(const SimulationParams& p) {
  const StorageFormat format = StorageFormat::of(p.storage);
  double bytes = 2.0 * static_cast<double>(format.light_bytes_per_cell) + 1.0;
  if (p.visibility) bytes += 2.0 * static_cast<double>(format.visibility_bytes_per_cell) + 2.0 * 4.0;
  return bytes;
}

/// The built-in Cornell box voxelized into exactly `dims` cells.
struct BenchScene {
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  std::vector<Light> lights;
};

BenchScene cornell_scene(const glm::ivec3& dims) {
  BenchScene s;
  const Scene scene = builtin_scene("cornell");
  s.grid = fit_grid_dims(scene.bounds(), dims);
  s.solid = voxelize_reference(scene, s.grid);
  s.lights = scene.lights;
  return s;
}

/// `count` lights at random non-solid cells of the scene (fixed seed), each of the same colour.
std::vector<Light> random_lights(const BenchScene& s, int count) {
  std::mt19937 rng(1234);
  std::vector<Light> lights;
  std::uniform_int_distribution<std::size_t> cell(0, s.grid.cell_count() - 1);
  while (static_cast<int>(lights.size()) < count) {
    const std::size_t c = cell(rng);
    if (s.solid[c]) continue;
    const int i = static_cast<int>(c % static_cast<std::size_t>(s.grid.dims.x));
    const int j =
        static_cast<int>((c / static_cast<std::size_t>(s.grid.dims.x)) % static_cast<std::size_t>(s.grid.dims.y));
    const int k =
        static_cast<int>(c / (static_cast<std::size_t>(s.grid.dims.x) * static_cast<std::size_t>(s.grid.dims.y)));
    Light l;
    l.position = s.grid.grid_to_world_point(glm::vec3(i, j, k) + glm::vec3(0.5f));
    l.color = glm::vec3(1.0f);
    lights.push_back(l);
  }
  return lights;
}

/// The copy kernel over two float4 buffers of `cells` cells each: the device's achievable bandwidth. The
/// machine's bandwidth drifts (other tenants, clocks), so the benchmark samples it next to every measured
/// case instead of once at the start, and each roofline fraction divides by the copy samples taken with it.
class CopyMeter {
 public:
  CopyMeter(const Device& device, std::size_t cells) : copy_(device, cells) {}
  /// One timed copy; returns bytes per second (read + write counted) and keeps the sample.
  double sample() {
    const auto start = clock_type::now();
    copy_.run();
    const double rate = copy_.bytes_moved() / seconds_since(start);
    all_.push_back(rate);
    return rate;
  }
  /// Median of every sample taken so far.
  double median_all() const { return median(all_); }
  double min_all() const { return all_.empty() ? 0.0 : *std::min_element(all_.begin(), all_.end()); }
  double max_all() const { return all_.empty() ? 0.0 : *std::max_element(all_.begin(), all_.end()); }
  std::size_t samples() const { return all_.size(); }
  const std::string& method() const { return copy_.method(); }

 private:
  DeviceCopy copy_;
  std::vector<double> all_;
};

struct Timing {
  double wall_seconds_per_update = 0.0;    ///< median over repetitions, wall clock around whole runs
  double device_seconds_per_update = 0.0;  ///< median, from OpenCL profiling events of the kernels
  double copy_bytes_per_second = 0.0;      ///< median of the copy samples taken between the repetitions
};

/// Warm-up, then `repetitions` runs of `updates` updates, each right after one copy sample; medians.
Timing time_simulation(Simulation& sim, int updates, int repetitions, CopyMeter& copy) {
  sim.step(std::max(1, updates / 2));
  sim.finish();
  std::vector<double> wall, device, copies;
  for (int r = 0; r < repetitions; ++r) {
    copies.push_back(copy.sample());
    sim.set_profiling(true);
    const auto start = clock_type::now();
    sim.step(updates);
    sim.finish();
    wall.push_back(seconds_since(start) / updates);
    device.push_back(sim.profiled_seconds() / updates);
    sim.set_profiling(false);
  }
  return {median(wall), median(device), median(copies)};
}

/// `rounds` rounds of one timed run of each simulation (`updates[i]` updates for simulation i), so that a machine
/// getting busier or quieter shows in all of them alike; each simulation's medians.
std::vector<Timing> time_interleaved(const std::vector<std::unique_ptr<Simulation>>& sims,
                                     const std::vector<int>& updates, int rounds, CopyMeter& copy) {
  std::vector<std::vector<double>> wall(sims.size()), device(sims.size()), copies(sims.size());
  for (int round = 0; round < rounds; ++round) {
    for (std::size_t i = 0; i < sims.size(); ++i) {
      const Timing t = time_simulation(*sims[i], updates[i], 1, copy);
      wall[i].push_back(t.wall_seconds_per_update);
      device[i].push_back(t.device_seconds_per_update);
      copies[i].push_back(t.copy_bytes_per_second);
    }
  }
  std::vector<Timing> out;
  for (std::size_t i = 0; i < sims.size(); ++i) out.push_back({median(wall[i]), median(device[i]), median(copies[i])});
  return out;
}

/// A wavy height field of at least `triangles` triangles: a stand-in for a large scanned or modelled mesh.
Scene generated_mesh(int triangles) {
  const int n = static_cast<int>(std::ceil(std::sqrt(triangles / 2.0)));
  Scene scene;
  scene.name = "generated height field";
  scene.materials.push_back({"default", glm::vec3(0.8f)});
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const float x = static_cast<float>(i) / static_cast<float>(n);
      const float z = static_cast<float>(j) / static_cast<float>(n);
      scene.positions.emplace_back(x * 10.0f, 1.0f + 0.8f * std::sin(x * 17.0f) * std::cos(z * 13.0f), z * 10.0f);
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const auto a = static_cast<std::uint32_t>(i + (n + 1) * j);
      const auto b = a + 1;
      const auto c = a + static_cast<std::uint32_t>(n + 1);
      const auto d = c + 1;
      scene.indices.insert(scene.indices.end(), {a, b, d, a, d, c});
      scene.triangle_material.insert(scene.triangle_material.end(), {0, 0});
    }
  }
  return scene;
}

struct Options {
  int platform = -1;
  int device = -1;
  std::string devices;  ///< --devices: "all" or P.D,P.D,...; empty for one device
  bool list_devices = false;
  bool quick = false;
  bool large = false;
  bool smoke = false;
  std::string json;
  std::string only;  ///< --only: one section alone (empty: all of them)
};

nlohmann::json result_json(const SimulationParams& p, const glm::ivec3& dims, int lights, int updates, const Timing& t,
                           int update_slabs) {
  const double copy_bytes_per_second = t.copy_bytes_per_second;
  const double cells = static_cast<double>(dims.x) * dims.y * dims.z;
  const double rate = cells / t.wall_seconds_per_update;
  const double bytes = bytes_per_cell_update(p);
  return {{"kernel", to_string(p.kernel)},
          {"neighbours", p.neighbours},
          {"storage", to_string(p.storage)},
          {"visibility", p.visibility},
          {"grid", {dims.x, dims.y, dims.z}},
          {"lights", lights},
          {"updates", updates},
          {"seconds", t.wall_seconds_per_update * updates},
          {"seconds_per_update", t.wall_seconds_per_update},
          {"device_seconds_per_update", t.device_seconds_per_update},
          {"cell_updates_per_s", rate},
          {"bytes_per_cell_update", bytes},
          {"achieved_bytes_per_s", rate * bytes},
          {"copy_bytes_per_s", copy_bytes_per_second},
          {"roofline_fraction", rate * bytes / copy_bytes_per_second},
          {"update_slabs", update_slabs}};
}

std::string device_label(const DeviceInfo& info) {
  return std::to_string(info.platform_index) + "." + std::to_string(info.device_index);
}

/// The device's identity, as every section of the JSON starts.
nlohmann::json device_json(const DeviceInfo& info) {
  return {{"selection", device_label(info)},
          {"platform_index", info.platform_index},
          {"device_index", info.device_index},
          {"device", info.name},
          {"type", info.type},
          {"platform", info.platform_name},
          {"platform_version", info.platform_version},
          {"device_version", info.device_version},
          {"driver", info.driver_version},
          {"compute_units", info.compute_units}};
}

/// The gather volume (docs/method.md section 12) on the Cornell box, its emitter lights, through irvol::Volume: the
/// ray tables (once per voxelization), bounces until a bounce changes the radiosity by less than 1e-4, and beside
/// it, on the same grid in the same run, the diffusion's final kernel (26 neighbours, f = 0.999, the lights model)
/// run to convergence at 1e-4 (as compare runs it). Then a point light moved by a fifth of the box, on the gather
/// engine itself: the bounces until the field is within 5 % (relative RMS of c0 over the open cells) of the field
/// settled at the new place, one bounce per frame in the viewer. --quick: 64^3; --smoke: 16^3.
nlohmann::json gather_volume_rows(Device& device, const Options& o, Progress& progress) {
  nlohmann::json rows = nlohmann::json::array();
  std::printf("\ngather volume (Cornell box, its emitter lights), against the final kernel's convergence:\n");
  for (int size : o.smoke ? std::vector<int>{16} : o.quick ? std::vector<int>{64} : std::vector<int>{64, 128}) {
    progress.step("gather " + std::to_string(size) + "^3");
    VolumeSetup setup;
    setup.resolution = size;
    setup.voxelizer = Voxelizer::Cpu;
    Volume volume(builtin_scene("cornell"), device, setup);
    const GridSpec& grid = volume.grid();
    const double trace_seconds = volume.gather()->trace_seconds();
    const VolumeRun settled = volume.settle(1e-4f, 1000);
    const double settle_seconds = settled.seconds;
    auto t0 = clock_type::now();
    volume.gather()->download_field();
    const double download_seconds = seconds_since(t0);

    VolumeSetup final_kernel = setup;
    final_kernel.engine = Engine::Diffusion;
    final_kernel.sources = SourceModel::Lights;
    final_kernel.diffusion.kernel = KernelKind::Final;
    final_kernel.diffusion.neighbours = 26;
    final_kernel.diffusion.preservation = 0.999f;
    volume.reconfigure(final_kernel);
    volume.advance(1);  // warm-up: the first launch compiles on some devices
    volume.restart();
    const VolumeRun final_run = volume.settle(1e-4f, 20000);
    const double final_seconds = final_run.seconds;

    // A point light moved, on the gather engine: settled at A, then at B from A's state (its bounce light kept),
    // against B settled alone.
    volume.reconfigure(setup);
    GatherVolume& gather = *volume.gather();
    const SurfaceCells& surfaces = volume.surfaces()->cells();
    DirectLight direct(device, grid, volume.solid(), surfaces);
    const Bounds b = volume.scene().bounds();
    Light moving;
    moving.color = glm::vec3(1.0f);
    moving.position = b.lo + glm::vec3(0.3f, 0.7f, 0.5f) * b.extent();
    const glm::vec3 to = b.lo + glm::vec3(0.5f, 0.7f, 0.5f) * b.extent();
    std::vector<Light> at_b = {moving};
    at_b[0].position = to;
    const std::vector<glm::vec3> direct_b = direct.compute(at_b);
    gather.set_direct(direct_b);
    gather.settle(1e-6f, 1000);
    const std::vector<float> settled_b = gather.download_mean_irradiance();
    gather.set_direct(direct.compute({moving}));
    gather.settle(1e-6f, 1000);
    gather.set_direct(direct_b, true);
    auto distance_to_b = [&] {
      const std::vector<float> now = gather.download_mean_irradiance();
      double d2 = 0.0, r2 = 0.0;
      for (std::size_t i = 0; i < now.size(); ++i) {
        d2 += (now[i] - settled_b[i]) * static_cast<double>(now[i] - settled_b[i]);
        r2 += settled_b[i] * static_cast<double>(settled_b[i]);
      }
      return r2 > 0.0 ? std::sqrt(d2 / r2) : 0.0;
    };
    int frames_to_5_percent = 0;
    double moved_distance = distance_to_b();
    const double first_distance = moved_distance;
    std::vector<double> bounce_seconds;
    while (moved_distance > 0.05 && frames_to_5_percent < 200) {
      const auto b0 = clock_type::now();
      gather.bounce();
      bounce_seconds.push_back(seconds_since(b0));
      ++frames_to_5_percent;
      moved_distance = distance_to_b();
    }
    const double bounce_ms = bounce_seconds.empty() ? 0.0 : median(bounce_seconds) * 1e3;
    const double frame_ms = bounce_ms + download_seconds * 1e3;
    rows.push_back({{"grid", {grid.dims.x, grid.dims.y, grid.dims.z}},
                    {"surface_cells", surfaces.size()},
                    {"probes", gather.probe_count()},
                    {"surface_rays", gather.options().surface_rays},
                    {"probe_rays", gather.options().probe_rays},
                    {"trace_seconds", trace_seconds},
                    {"bounces_to_settle", settled.convergence.updates},
                    {"settled", settled.convergence.converged},
                    {"settle_seconds", settle_seconds},
                    {"field_download_seconds", download_seconds},
                    {"final_kernel_updates", final_run.convergence.updates},
                    {"final_kernel_converged", final_run.convergence.converged},
                    {"final_kernel_seconds", final_seconds},
                    {"moved_light_start_distance", first_distance},
                    {"moved_light_frames_to_5_percent", frames_to_5_percent},
                    {"moved_light_ms_per_bounce", bounce_ms},
                    {"moved_light_ms_per_frame_without_render", frame_ms}});
    std::printf(
        "  %dx%dx%d: %zu surface cells, %zu probes: ray tables %.3f s, %d bounces to settle in %.3f s (%s); final "
        "kernel %d updates in %.3f s: gather %.2fx faster (%.2fx with the ray tables); light moved: %.3f of "
        "the field off, within 5 %% after %d bounces of %.1f ms (%.1f ms a frame with the field's download: %.0f "
        "frames/s before rendering)\n",
        grid.dims.x, grid.dims.y, grid.dims.z, surfaces.size(), gather.probe_count(), trace_seconds,
        settled.convergence.updates, settle_seconds, settled.convergence.converged ? "settled" : "NOT settled",
        final_run.convergence.updates, final_seconds, final_seconds / settle_seconds,
        final_seconds / (settle_seconds + trace_seconds), first_distance, frames_to_5_percent, bounce_ms, frame_ms,
        frame_ms > 0.0 ? 1e3 / frame_ms : 0.0);
  }
  return rows;
}

/// The built-in Cornell box with a cube a sixteenth of the box wide standing on its floor, its centre `x` world
/// units right of the box's centre line (white, the floor's material).
Scene cornell_with_block(float x) {
  Scene scene = builtin_scene("cornell");
  const Bounds b = scene.bounds();
  const glm::vec3 e = b.extent();
  const float half = std::max({e.x, e.y, e.z}) / 32.0f;
  const glm::vec3 centre(b.lo.x + 0.5f * e.x + x, b.lo.y + 0.02f * e.y + half, b.lo.z + 0.5f * e.z);
  append_box(scene, centre - glm::vec3(half), centre + glm::vec3(half), 0);
  return scene;
}

/// Relative RMS distance of a to b (0 when b is dark).
double relative_rms(const std::vector<float>& a, const std::vector<float>& b) {
  double d2 = 0.0, r2 = 0.0;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) {
    d2 += (a[i] - b[i]) * static_cast<double>(a[i] - b[i]);
    r2 += b[i] * static_cast<double>(b[i]);
  }
  return r2 > 0.0 ? std::sqrt(d2 / r2) : 0.0;
}

/// Moving geometry on the gather volume: a block a sixteenth of the Cornell box wide moves one cell per frame across
/// the floor, each frame Volume::update_geometry then one bounce. Per frame (median over the frames): the seconds of
/// the voxels, the surface cells, their direct light, the rays and the bounce, and the share of rays traced again,
/// against a full preparation of the same scene in the same run. Then the block stops: frames (one bounce each) until
/// the field (c0) is within 5 % and 1 % (relative RMS) of a fresh volume settled at the last pose. --quick: 64^3;
/// --smoke: 16^3.
nlohmann::json moving_geometry_rows(Device& device, const Options& o, Progress& progress) {
  nlohmann::json rows = nlohmann::json::array();
  std::printf("\nmoving geometry (gather volume, a block 1/16 of the Cornell box moving a cell per frame):\n");
  for (int size : o.smoke ? std::vector<int>{16} : o.quick ? std::vector<int>{64} : std::vector<int>{64, 128}) {
    progress.step("moving geometry " + std::to_string(size) + "^3");
    VolumeSetup setup;
    setup.resolution = size;
    setup.bounds = builtin_scene("cornell").bounds();  // the block stays inside the box
    const int frames = o.smoke ? 3 : 12;
    // Full preparations of the first pose (warmed: the kernels are compiled), timed as fresh volumes, alternating
    // the plain march (cell by cell, the default) and the one with empty-space skipping.
    VolumeSetup plain = setup;
    plain.gather.empty_space_skipping = false;
    VolumeSetup skipping_setup = setup;
    skipping_setup.gather.empty_space_skipping = true;
    { Volume warm(cornell_with_block(0.0f), device, skipping_setup); }
    { Volume warm(cornell_with_block(0.0f), device, plain); }
    std::vector<double> full, full_skipping, trace, trace_skipping;
    for (int round = 0; round < (o.smoke ? 1 : 2); ++round) {
      for (const bool skipping : {false, true}) {
        const auto t = clock_type::now();
        const Volume v(cornell_with_block(0.0f), device, skipping ? skipping_setup : plain);
        (skipping ? full_skipping : full).push_back(seconds_since(t));
        (skipping ? trace_skipping : trace).push_back(v.gather()->trace_seconds());
      }
    }
    const double full_seconds = median(full);
    Volume volume(cornell_with_block(0.0f), device, setup);
    const double cell = volume.grid().cell_size;
    const float start_x = -static_cast<float>(frames / 2) * static_cast<float>(cell);
    volume.update_geometry(cornell_with_block(start_x));
    volume.settle(1e-4f, 1000);
    std::vector<double> voxel, surface, direct, rays, bounce, update, share, total;
    for (int f = 1; f <= frames; ++f) {
      const Scene posed = cornell_with_block(start_x + static_cast<float>(f) * static_cast<float>(cell));
      const GeometryUpdate u = volume.update_geometry(posed);
      const VolumeRun run = volume.advance(1);
      voxel.push_back(u.voxel_seconds);
      surface.push_back(u.surface_seconds);
      direct.push_back(u.direct_seconds);
      rays.push_back(u.ray_seconds);
      update.push_back(u.seconds);
      bounce.push_back(run.seconds);
      total.push_back(u.seconds + run.seconds);
      share.push_back(u.rays > 0 ? static_cast<double>(u.rays_traced) / static_cast<double>(u.rays) : 0.0);
    }
    const Scene last = cornell_with_block(start_x + static_cast<float>(frames) * static_cast<float>(cell));
    Volume fresh(last, device, setup);
    fresh.settle(1e-6f, 1000);
    const std::vector<float> settled = fresh.mean_irradiance();
    double distance = relative_rms(volume.mean_irradiance(), settled);
    const double stop_distance = distance;
    int to_5 = distance <= 0.05 ? 0 : -1, to_1 = distance <= 0.01 ? 0 : -1;
    for (int f = 1; f <= 200 && to_1 < 0; ++f) {
      volume.advance(1);
      distance = relative_rms(volume.mean_irradiance(), settled);
      if (to_5 < 0 && distance <= 0.05) to_5 = f;
      if (to_1 < 0 && distance <= 0.01) to_1 = f;
    }
    const GridSpec& grid = volume.grid();
    const double geometry = median(voxel) + median(surface) + median(direct) + median(rays);
    rows.push_back({{"grid", {grid.dims.x, grid.dims.y, grid.dims.z}},
                    {"frames", frames},
                    {"full_preparation_seconds", full_seconds},
                    {"full_preparation_skipping_seconds", median(full_skipping)},
                    {"ray_tables_seconds", median(trace)},
                    {"ray_tables_skipping_seconds", median(trace_skipping)},
                    {"voxel_seconds", median(voxel)},
                    {"surface_seconds", median(surface)},
                    {"direct_seconds", median(direct)},
                    {"ray_seconds", median(rays)},
                    {"update_seconds", median(update)},
                    {"bounce_seconds", median(bounce)},
                    {"frame_seconds", median(total)},
                    {"rays_retraced_share", median(share)},
                    {"full_over_geometry_update", geometry > 0.0 ? full_seconds / geometry : 0.0},
                    {"stop_distance", stop_distance},
                    {"frames_to_5_percent", to_5},
                    {"frames_to_1_percent", to_1}});
    std::printf("  %dx%dx%d: full preparation %.3f s (with empty-space skipping %.3f s: %.2fx faster), of it the ray "
                "tables %.3f s (skipping %.3f s: %.2fx faster)\n",
                grid.dims.x, grid.dims.y, grid.dims.z, full_seconds, median(full_skipping), full_seconds / median(full_skipping),
                median(trace), median(trace_skipping), median(trace) / median(trace_skipping));
    std::printf(
        "  %dx%dx%d: full preparation %.3f s; a frame: voxels %.1f ms, surface cells %.1f ms, direct light %.1f ms, "
        "rays %.1f ms (%.2f %% traced again), bounce %.1f ms: update %.1f ms = 1/%.0f of a full preparation; "
        "stopped %.3f off, within 5 %% after %d frames, 1 %% after %d\n",
        grid.dims.x, grid.dims.y, grid.dims.z, full_seconds, median(voxel) * 1e3, median(surface) * 1e3,
        median(direct) * 1e3, median(rays) * 1e3, 100.0 * median(share), median(bounce) * 1e3, median(update) * 1e3,
        median(update) > 0.0 ? full_seconds / median(update) : 0.0, stop_distance, to_5, to_1);
  }
  return rows;
}

/// The built-in Cornell box at `size` cells across (one cell of padding), its surface cells and its direct lights
/// (the emitter pieces of its quad).
struct CornellSurfaces {
  Scene scene;
  GridSpec grid;
  std::vector<std::uint8_t> solid;
  SurfaceCells surfaces;
  std::vector<Light> lights;
};

CornellSurfaces cornell_surfaces(int size) {
  CornellSurfaces c;
  c.scene = builtin_scene("cornell");
  c.grid = fit_grid(c.scene.bounds(), size, 1);
  c.solid = voxelize_reference(c.scene, c.grid);
  c.surfaces = find_surface_cells(c.scene, c.grid, c.solid);
  c.lights = direct_lights(c.scene, c.grid);
  return c;
}

/// The whole benchmark on one device: prints its tables and returns its figures (the single-device JSON).
/// `prefix` starts the progress line (the device, when several run in one process).
nlohmann::json run_device(const Options& o, const DeviceSelection& selection, const std::string& prefix) {
  Device device = Device::open(selection, env::device_options());
  const DeviceInfo& info = device.info();
  if (o.only == "moving-geometry") {
    Progress progress(o.smoke ? 1 : o.quick ? 1 : 2, prefix);
    nlohmann::json out = device_json(info);
    out.update({{"quick", o.quick}, {"smoke", o.smoke}, {"moving_geometry", moving_geometry_rows(device, o, progress)}});
    return out;
  }
  // --smoke: tiny grids and the headline variant only, so that a run checks that every step works on a device
  // in seconds; its figures say nothing about speed.
  const int big = o.smoke ? 32 : o.large ? 512 : 256;
  const int repetitions = o.smoke ? 1 : o.quick ? 3 : 5;
  // The ratio sweeps (light counts, sizes, OpenCL against the peer) take the median of more rounds: their
  // goals have margins of 5 to 20 %, and one round lasts milliseconds.
  const int ratio_rounds = o.smoke ? 3 : 4 * repetitions + 1;

  std::vector<int> sizes = o.smoke   ? std::vector<int>{16}
                           : o.quick ? std::vector<int>{64, 128, 256}
                                     : std::vector<int>{32, 64, 128, 256};
  if (o.large && !o.smoke) sizes.push_back(512);

  // Which variants run at which sizes: everything at 64^3; the headline variant (contribution, 6, float/half)
  // at every size; the full matrix at every size unless --quick.
  struct Case {
    SimulationParams params;
    int size;
  };
  std::vector<Case> cases;
  for (int size : sizes) {
    for (KernelKind kernel : {KernelKind::Blur, KernelKind::Contribution, KernelKind::Final}) {
      for (int neighbours : {6, 18, 26}) {
        for (Storage storage : {Storage::Float, Storage::Half}) {
          for (bool visibility : {false, true}) {
            const bool headline = kernel == KernelKind::Contribution && neighbours == 6 && !visibility;
            if (o.quick && size != 64 && !headline) continue;
            if (o.quick && size == 64 && visibility && neighbours != 6) continue;
            if (o.smoke && !headline) continue;
            SimulationParams p;
            p.kernel = kernel;
            p.neighbours = neighbours;
            p.preservation = kernel == KernelKind::Blur ? 1.0f : 0.99f;
            p.storage = storage;
            p.visibility = visibility;
            cases.push_back({p, size});
          }
        }
      }
    }
  }
  const std::vector<int> light_counts = {1, 16, 256, 4096};
  Progress progress(static_cast<int>(cases.size() + light_counts.size() + sizes.size() * 4 + 8), prefix);

  progress.step("copy kernel");
  const std::size_t copy_cells = static_cast<std::size_t>(big) * big * big;
  CopyMeter copy(device, copy_cells);
  for (int r = 0; r < repetitions; ++r) copy.sample();

  nlohmann::json results = nlohmann::json::array();
  std::vector<BenchScene> scenes;
  for (int size : sizes) scenes.push_back(cornell_scene(glm::ivec3(size)));
  const auto scene_of = [&](int size) -> const BenchScene& {
    return scenes[static_cast<std::size_t>(std::find(sizes.begin(), sizes.end(), size) - sizes.begin())];
  };
  const auto updates_for = [&](int size) { return size >= 256 ? (o.quick ? 3 : 5) : size >= 128 ? 10 : 40; };

  std::printf("device: %s (%s, driver %s, %u compute units)\n", info.name.c_str(), info.platform_name.c_str(),
              info.driver_version.c_str(), info.compute_units);
  std::printf(
      "copy bandwidth (%d^3 float4 buffers, the fastest way: %s): %.2f GB/s at the start; each row's\n"
      "roofline divides by the copy runs interleaved with its own repetitions (the copy GB/s column)\n\n",
      big, copy.method().c_str(), copy.median_all() / 1e9);
  std::printf("%-13s %3s %-5s %-3s %9s %12s %12s %9s %8s %8s %9s %6s\n", "kernel", "nb", "store", "vis", "grid",
              "ms/update", "device ms", "Mcell/s", "B/cell", "copy GB/s", "roofline", "slabs");
  for (const Case& c : cases) {
    progress.step(to_string(c.params.kernel) + " " + std::to_string(c.params.neighbours) + " " +
                  to_string(c.params.storage) + (c.params.visibility ? " visibility " : " ") + std::to_string(c.size) +
                  "^3");
    const BenchScene& s = scene_of(c.size);
    Simulation::check_fits(device, s.grid, c.params);
    Simulation sim(device, s.grid, s.solid, c.params);
    sim.set_lights(s.lights);
    sim.reset();
    const int updates = updates_for(c.size);
    const Timing t = time_simulation(sim, updates, repetitions, copy);
    nlohmann::json r =
        result_json(c.params, s.grid.dims, static_cast<int>(s.lights.size()), updates, t, sim.update_slabs());
    r["variant"] = sim.variant_description();
    results.push_back(r);
    std::printf("%-13s %3d %-5s %-3s %6d^3 %12.3f %12.3f %9.1f %8.0f %9.2f %9.3f %6d\n",
                to_string(c.params.kernel).c_str(), c.params.neighbours, to_string(c.params.storage).c_str(),
                c.params.visibility ? "yes" : "no", c.size, t.wall_seconds_per_update * 1e3,
                t.device_seconds_per_update * 1e3, r["cell_updates_per_s"].get<double>() / 1e6,
                r["bytes_per_cell_update"].get<double>(), t.copy_bytes_per_second / 1e9,
                r["roofline_fraction"].get<double>(), sim.update_slabs());
    std::printf("    %s\n", sim.variant_description().c_str());
  }

  // Light-count sweep: the same grid and kernel, 1 to 4096 lights. The counts are timed in interleaved
  // rounds, one run each per round, and the median round taken, so that a machine getting busier or quieter
  // during the sweep does not show as a cost of more lights.
  const int sweep_size = o.smoke ? sizes.front() : 128;
  nlohmann::json light_sweep = nlohmann::json::array();
  std::printf("\nlight count (contribution, 6, float, %d^3; median of %d interleaved rounds):\n", sweep_size,
              ratio_rounds);
  SimulationParams sweep_params;
  sweep_params.kernel = KernelKind::Contribution;
  sweep_params.neighbours = 6;
  std::vector<std::unique_ptr<Simulation>> sweep;
  for (int count : light_counts) {
    progress.step(std::to_string(count) + " lights");
    const BenchScene& s = scene_of(sweep_size);
    sweep.push_back(std::make_unique<Simulation>(device, s.grid, s.solid, sweep_params));
    sweep.back()->set_lights(random_lights(s, count));
    sweep.back()->reset();
  }
  const std::vector<Timing> light_timings =
      time_interleaved(sweep, std::vector<int>(sweep.size(), updates_for(sweep_size)), ratio_rounds, copy);
  const double one_light = light_timings[0].wall_seconds_per_update;
  for (std::size_t i = 0; i < sweep.size(); ++i) {
    const Timing& t = light_timings[i];
    nlohmann::json r = result_json(sweep_params, scene_of(sweep_size).grid.dims, light_counts[i],
                                   updates_for(sweep_size), t, sweep[i]->update_slabs());
    r["cost_vs_one_light"] = t.wall_seconds_per_update / one_light;
    light_sweep.push_back(r);
    results.push_back(r);
    std::printf("  %5d lights: %8.3f ms/update, %.3fx one light\n", light_counts[i], t.wall_seconds_per_update * 1e3,
                t.wall_seconds_per_update / one_light);
  }
  sweep.clear();

  // The diffusion kernel's shapes (docs/devices.md) on this device, whichever it would choose: runs of 4 cells,
  // one cell per work-item reading the light buffer, and one cell reading through an image where the device
  // has images; contribution/6 at the largest size, float and half, each timed as the main sweep's rows.
  nlohmann::json shape_sweep = nlohmann::json::array();
  {
    const BenchScene& s = scene_of(sizes.back());
    std::printf("\nkernel shape (contribution, 6, %d^3; %s chooses %s):\n", sizes.back(), info.name.c_str(),
                to_string(chosen_update_shape(info, device.options())).c_str());
    struct Shape {
      UpdateShape shape;
      LightReads reads;
    };
    for (const Shape& shape :
         {Shape{UpdateShape::Runs, LightReads::Auto}, Shape{UpdateShape::Cells, LightReads::Buffer},
          Shape{UpdateShape::Cells, LightReads::Image}}) {
      if (shape.reads == LightReads::Image && !info.image_support) continue;
      DeviceOptions options = device.options();
      options.update_shape = shape.shape;
      options.light_reads = shape.reads;
      Device shaped = Device::open(selection, options);
      for (Storage storage : {Storage::Float, Storage::Half}) {
        SimulationParams p;
        p.kernel = KernelKind::Contribution;
        p.neighbours = 6;
        p.preservation = 0.99f;
        p.storage = storage;
        const std::string name =
            to_string(shape.shape) + (shape.shape == UpdateShape::Cells
                                          ? (shape.reads == LightReads::Image ? ", image reads" : ", buffer reads")
                                          : std::string());
        try {
          Simulation sim(shaped, s.grid, s.solid, p);
          sim.set_lights(s.lights);
          sim.reset();
          const Timing t = time_simulation(sim, updates_for(sizes.back()), repetitions, copy);
          nlohmann::json r = result_json(p, s.grid.dims, static_cast<int>(s.lights.size()), updates_for(sizes.back()),
                                         t, sim.update_slabs());
          r["shape"] = name;
          r["variant"] = sim.variant_description();
          shape_sweep.push_back(r);
          std::printf("  %-22s %-5s %9.3f ms/update %9.1f Mcell/s  roofline %.3f\n", name.c_str(),
                      to_string(storage).c_str(), t.wall_seconds_per_update * 1e3,
                      r["cell_updates_per_s"].get<double>() / 1e6, r["roofline_fraction"].get<double>());
        } catch (const Error& e) {
          std::printf("  %-22s %-5s not run: %s\n", name.c_str(), to_string(storage).c_str(), e.what());
        }
      }
    }
  }

  // Cost per cell across grid sizes, float and half, timed like the light-count sweep in interleaved rounds:
  // the main sweep's rows run seconds to minutes apart, and a shared machine's speed drifts in that time.
  struct SweepCase {
    int size;
    Storage storage;
  };
  std::vector<SweepCase> size_cases;
  for (int size : sizes) {
    if (!o.smoke && (size < 64 || size > 256)) continue;
    for (Storage storage : {Storage::Float, Storage::Half}) size_cases.push_back({size, storage});
  }
  nlohmann::json size_sweep = nlohmann::json::array();
  std::printf("\ncost per cell (contribution, 6; median of %d interleaved rounds):\n", ratio_rounds);
  for (const SweepCase& c : size_cases) {
    progress.step("cost per cell " + std::to_string(c.size) + "^3 " + to_string(c.storage));
    const BenchScene& s = scene_of(c.size);
    SimulationParams p = sweep_params;
    p.storage = c.storage;
    Simulation::check_fits(device, s.grid, p);
    sweep.push_back(std::make_unique<Simulation>(device, s.grid, s.solid, p));
    sweep.back()->set_lights(s.lights);
    sweep.back()->reset();
  }
  std::vector<int> size_updates;
  for (const SweepCase& c : size_cases) size_updates.push_back(updates_for(c.size));
  const std::vector<Timing> size_timings = time_interleaved(sweep, size_updates, ratio_rounds, copy);
  double fastest = 0.0, slowest = 0.0;
  for (std::size_t i = 0; i < sweep.size(); ++i) {
    const Timing& t = size_timings[i];
    const BenchScene& s = scene_of(size_cases[i].size);
    SimulationParams p = sweep_params;
    p.storage = size_cases[i].storage;
    nlohmann::json r =
        result_json(p, s.grid.dims, static_cast<int>(s.lights.size()), size_updates[i], t, sweep[i]->update_slabs());
    const double rate = r["cell_updates_per_s"].get<double>();
    if (p.storage == Storage::Float) {
      fastest = std::max(fastest, rate);
      slowest = slowest == 0.0 ? rate : std::min(slowest, rate);
    }
    size_sweep.push_back(r);
    std::printf("  %4d^3 %-5s: %8.3f ms/update, %7.1f M cell updates/s, %.3f ns per cell update, %d slab(s)\n",
                size_cases[i].size, to_string(p.storage).c_str(), t.wall_seconds_per_update * 1e3, rate / 1e6,
                1e9 / rate, sweep[i]->update_slabs());
  }
  if (slowest > 0.0) std::printf("  float spread (fastest / slowest): %.2fx\n", fastest / slowest);
  sweep.clear();

  // The thesis's workloads: its CPU real-time limit and its 8800 GTX figure, 9 updates per frame.
  nlohmann::json thesis = nlohmann::json::array();
  std::printf("\nthesis workloads (9 updates per frame):\n");
  const std::vector<glm::ivec3> thesis_grids =
      o.smoke ? std::vector<glm::ivec3>{glm::ivec3(16, 8, 16)}
              : std::vector<glm::ivec3>{glm::ivec3(64, 32, 64), glm::ivec3(128, 64, 128)};
  for (const glm::ivec3& dims : thesis_grids) {
    for (Storage storage : {Storage::Float, Storage::Half}) {
      progress.step("thesis workload");
      const BenchScene s = cornell_scene(dims);
      SimulationParams p;
      p.kernel = KernelKind::Contribution;
      p.neighbours = 6;
      p.storage = storage;
      Simulation sim(device, s.grid, s.solid, p);
      sim.set_lights(s.lights);
      sim.reset();
      sim.step(9);
      sim.finish();
      const int frames = o.smoke ? 2 : o.quick ? 10 : 30;
      std::vector<double> frame_times;
      for (int f = 0; f < frames; ++f) {
        const auto start = clock_type::now();
        sim.step(9);
        sim.finish();
        frame_times.push_back(seconds_since(start));
      }
      const double frame = median(frame_times);
      const double cells = static_cast<double>(dims.x) * dims.y * dims.z;
      thesis.push_back({{"grid", {dims.x, dims.y, dims.z}},
                        {"storage", to_string(storage)},
                        {"kernel", "contribution"},
                        {"neighbours", 6},
                        {"updates_per_frame", 9},
                        {"cell_updates_per_frame", cells * 9},
                        {"frame_seconds", frame},
                        {"frames_per_second", 1.0 / frame}});
      std::printf("  %dx%dx%d %-5s: %8.2f ms/frame, %7.1f frames/s (%.0f cell updates/frame)\n", dims.x, dims.y, dims.z,
                  to_string(storage).c_str(), frame * 1e3, 1.0 / frame, cells * 9);
    }
  }

  // Peers on the same machine, same grids: the plain C++ reference and the OpenMP implementation.
  nlohmann::json references = nlohmann::json::array();
  std::printf("\npeers (contribution, 6 neighbours, float):\n");
  for (int size : sizes) {
    const BenchScene& s = scene_of(size);
    SimulationParams p;
    p.kernel = KernelKind::Contribution;
    p.neighbours = 6;
    progress.step("C++ reference " + std::to_string(size) + "^3");
    ReferenceSimulation ref(s.grid, s.solid, p);
    ref.set_lights(s.lights);
    ref.reset();
    std::vector<double> ref_times;
    const int ref_updates = size >= 256 ? 1 : size >= 128 ? 2 : 5;
    for (int r = 0; r < (o.quick ? 1 : 3); ++r) {
      const auto start = clock_type::now();
      ref.step(ref_updates);
      ref_times.push_back(seconds_since(start) / ref_updates);
    }
    progress.step("OpenMP peer " + std::to_string(size) + "^3");
    const std::vector<LightPlacement> placements = place_lights(s.grid, s.solid, s.lights);
    // The peer must compute what the reference computes: it starts from zero light and injects at the end of
    // each step, so its update n + 1 is the reference's update n (which starts from the injected lights).
    OpenMpPeer check(s.grid.dims, s.solid, p.preservation);
    for (const LightPlacement& l : placements) {
      if (l.injected) check.set_source(l.cell, l.color);
    }
    for (int u = 0; u <= ref.updates_run(); ++u) check.step();
    const std::vector<float> want = ref.light_flat();
    float largest = 0.0f, difference = 0.0f;
    for (int k = 0; k < s.grid.dims.z; ++k) {
      for (int j = 0; j < s.grid.dims.y; ++j) {
        for (int i = 0; i < s.grid.dims.x; ++i) {
          const std::size_t c = 3 * (static_cast<std::size_t>(i) +
                                     static_cast<std::size_t>(s.grid.dims.x) *
                                         (static_cast<std::size_t>(j) +
                                          static_cast<std::size_t>(s.grid.dims.y) * static_cast<std::size_t>(k)));
          const glm::vec3 got = check.light(i, j, k);
          for (int ch = 0; ch < 3; ++ch) {
            largest = std::max(largest, std::abs(want[c + static_cast<std::size_t>(ch)]));
            difference = std::max(difference, std::abs(got[ch] - want[c + static_cast<std::size_t>(ch)]));
          }
        }
      }
    }
    const float peer_error = largest > 0.0f ? difference / largest : difference;
    if (peer_error > 1e-5f) {
      std::fprintf(stderr,
                   "irvol-bench: the OpenMP peer differs from the C++ reference at %d^3 by %g of the largest "
                   "value (tolerance 1e-5): its timings compare against wrong work\n",
                   size, peer_error);
    }
    OpenMpPeer peer(s.grid.dims, s.solid, p.preservation);
    for (const LightPlacement& l : placements) {
      if (l.injected) peer.set_source(l.cell, l.color);
    }
    peer.step();
    // OpenCL is timed again here, in rounds alternating with the peer (the same kernel, grid and lights as the
    // reference): the main sweep's figure for it was taken minutes before, and this machine drifts by more
    // than the ratio's margin in minutes.
    Simulation sim(device, s.grid, s.solid, p);
    sim.set_lights(s.lights);
    sim.reset();
    std::vector<double> peer_times, opencl_times;
    const int peer_updates = updates_for(size);
    for (int r = 0; r < ratio_rounds; ++r) {
      opencl_times.push_back(time_simulation(sim, peer_updates, 1, copy).wall_seconds_per_update);
      const auto start = clock_type::now();
      for (int u = 0; u < peer_updates; ++u) peer.step();
      peer_times.push_back(seconds_since(start) / peer_updates);
    }
    const double opencl = median(opencl_times);
    const double cells = static_cast<double>(size) * size * size;
    references.push_back({{"name", "plain C++ reference"},
                          {"grid", {size, size, size}},
                          {"threads", 1},
                          {"seconds_per_update", median(ref_times)},
                          {"cell_updates_per_s", cells / median(ref_times)},
                          {"opencl_seconds_per_update", opencl},
                          {"opencl_speedup", median(ref_times) / opencl}});
    references.push_back({{"name", "OpenMP C++"},
                          {"grid", {size, size, size}},
                          {"threads", peer.threads()},
                          {"seconds_per_update", median(peer_times)},
                          {"cell_updates_per_s", cells / median(peer_times)},
                          {"opencl_seconds_per_update", opencl},
                          {"opencl_speedup", median(peer_times) / opencl},
                          {"max_relative_difference_to_reference", peer_error}});
    std::printf(
        "  %3d^3: reference %9.3f ms, OpenMP (%d threads) %8.3f ms, OpenCL %8.3f ms: %.2fx the reference, "
        "%.2fx OpenMP (the peer's light within %.1g of the reference's)\n",
        size, median(ref_times) * 1e3, peer.threads(), median(peer_times) * 1e3, opencl * 1e3,
        median(ref_times) / opencl, median(peer_times) / opencl, static_cast<double>(peer_error));
  }

  // Voxelization of a large generated mesh into 256^3 (--smoke: a small one into 32^3), on the CPU and with OpenCL.
  progress.step("voxelization");
  const Scene mesh = generated_mesh(o.smoke ? 2000 : 250000);
  const GridSpec vox_grid = fit_grid(mesh.bounds(), o.smoke ? 32 : 256);
  auto start = clock_type::now();
  const auto cpu = voxelize_reference(mesh, vox_grid);
  const double cpu_seconds = seconds_since(start);
  voxelize_on_device(device, mesh, vox_grid);  // warm-up: kernel build
  start = clock_type::now();
  const auto gpu = voxelize_on_device(device, mesh, vox_grid);
  const double device_seconds = seconds_since(start);
  const nlohmann::json voxelization = {{"triangles", mesh.triangle_count()},
                                       {"grid", {vox_grid.dims.x, vox_grid.dims.y, vox_grid.dims.z}},
                                       {"cpu_seconds", cpu_seconds},
                                       {"opencl_seconds", device_seconds},
                                       {"identical", cpu == gpu}};
  std::printf("\nvoxelization of %zu triangles into %dx%dx%d: CPU %.3f s, OpenCL %.3f s (%s)\n", mesh.triangle_count(),
              vox_grid.dims.x, vox_grid.dims.y, vox_grid.dims.z, cpu_seconds, device_seconds,
              cpu == gpu ? "identical" : "DIFFERENT");

  // Direct light at surface cells (docs/method.md section 10): DirectLight::compute on the Cornell box with its
  // emitter lights (direct_lights). --quick: 64^3 only, one timed run; --smoke: 16^3. 128^3 runs once: it takes
  // about a minute on 2 CPU cores.
  nlohmann::json direct_light = nlohmann::json::array();
  std::printf("\ndirect light at surface cells (Cornell box, its emitter lights):\n");
  for (int size : o.smoke ? std::vector<int>{16} : o.quick ? std::vector<int>{64} : std::vector<int>{64, 128}) {
    progress.step("direct light " + std::to_string(size) + "^3");
    const CornellSurfaces c = cornell_surfaces(size);
    const GridSpec& grid = c.grid;
    const std::vector<std::uint8_t>& solid = c.solid;
    const SurfaceCells& surfaces = c.surfaces;
    const std::vector<Light>& lights = c.lights;
    DirectLight direct(device, grid, solid, surfaces);
    direct.compute({lights.front()});  // warm-up: the first launch compiles on some devices
    std::vector<double> wall, kernel_seconds;
    for (int r = 0; r < (o.quick || o.smoke || size >= 128 ? 1 : 3); ++r) {
      const auto t0 = clock_type::now();
      direct.compute(lights);
      wall.push_back(seconds_since(t0));
      kernel_seconds.push_back(direct.last_kernel_seconds());
    }
    const double seconds = median(wall);
    const double pairs = static_cast<double>(lights.size()) * static_cast<double>(surfaces.size());
    direct_light.push_back({{"grid", {grid.dims.x, grid.dims.y, grid.dims.z}},
                            {"surface_cells", surfaces.size()},
                            {"lights", lights.size()},
                            {"seconds", seconds},
                            {"device_seconds", median(kernel_seconds)},
                            {"ns_per_light_cell", seconds * 1e9 / pairs}});
    std::printf("  %dx%dx%d: %zu surface cells, %zu lights: %.3f s (device %.3f s), %.1f ns per light x cell\n",
                grid.dims.x, grid.dims.y, grid.dims.z, surfaces.size(), lights.size(), seconds, median(kernel_seconds),
                seconds * 1e9 / pairs);
  }

  const nlohmann::json gather_rows = gather_volume_rows(device, o, progress);  // bench.json's "directional"
  const nlohmann::json moving_rows = moving_geometry_rows(device, o, progress);

  std::printf("\ncopy bandwidth over the whole run: median %.2f GB/s of %zu runs (%.2f to %.2f)\n",
              copy.median_all() / 1e9, copy.samples(), copy.min_all() / 1e9, copy.max_all() / 1e9);

  const double copy_median = copy.median_all();
  nlohmann::json out = device_json(info);
  out.update({{"copy_bytes_per_s", copy_median},
              {"copy_gb_per_s", copy_median / 1e9},
              {"copy_samples", copy.samples()},
              {"copy_method", copy.method()},
              {"copy_gb_per_s_min", copy.min_all() / 1e9},
              {"copy_gb_per_s_max", copy.max_all() / 1e9},
              {"quick", o.quick},
              {"smoke", o.smoke},
              {"results", results},
              {"light_sweep", light_sweep},
              {"shape_sweep", shape_sweep},
              {"size_sweep", size_sweep},
              {"thesis_workloads", thesis},
              {"references", references},
              {"voxelization", voxelization},
              {"direct_light", direct_light},
              {"directional", gather_rows},
              {"moving_geometry", moving_rows}});
  return out;
}

/// A non-empty run of decimal digits as an index; -1 for anything else.
int parse_index(const std::string& text) {
  if (text.empty() || text.size() > 6 ||
      !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }))
    return -1;
  return std::stoi(text);
}

/// The devices `--devices` names, in its order: "all" (every device of every platform, as `irvol devices`
/// numbers them) or a comma-separated list of P.D, each present and named once.
std::vector<DeviceInfo> parse_devices(const std::string& text) {
  const std::vector<DeviceInfo> present = list_devices();
  if (text == "all") {
    if (present.empty()) throw DeviceError("--devices all: no OpenCL device is present");
    return present;
  }
  std::vector<DeviceInfo> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = text.find(',', start);
    const std::string item = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    const std::size_t dot = item.find('.');
    const int platform = dot == std::string::npos ? -1 : parse_index(item.substr(0, dot));
    const int index = dot == std::string::npos ? -1 : parse_index(item.substr(dot + 1));
    if (platform < 0 || index < 0) {
      throw UsageError("--devices '" + text +
                       "': expected all or a comma-separated list of P.D (as `irvol devices` "
                       "numbers them), got '" +
                       item + "'");
    }
    const auto found = std::find_if(present.begin(), present.end(), [&](const DeviceInfo& d) {
      return d.platform_index == platform && d.device_index == index;
    });
    if (found == present.end()) {
      std::string listed;
      for (const DeviceInfo& d : present) listed += (listed.empty() ? "" : ", ") + device_label(d);
      throw UsageError("--devices: there is no device " + item + " (present: " + (listed.empty() ? "none" : listed) +
                       ")");
    }
    if (std::any_of(out.begin(), out.end(), [&](const DeviceInfo& d) { return device_label(d) == item; })) {
      throw UsageError("--devices: device " + item + " is listed twice");
    }
    out.push_back(*found);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

/// A main-sweep row's case: kernel/neighbours/storage[+vis] and grid.
std::string case_name(const nlohmann::json& r) {
  const auto& g = r["grid"];
  const int x = g[0].get<int>(), y = g[1].get<int>(), z = g[2].get<int>();
  const std::string grid = x == y && y == z ? std::to_string(x) + "^3"
                                            : std::to_string(x) + "x" + std::to_string(y) + "x" + std::to_string(z);
  return r["kernel"].get<std::string>() + "/" + std::to_string(r["neighbours"].get<int>()) + "/" +
         r["storage"].get<std::string>() + (r["visibility"].get<bool>() ? "+vis" : "") + " " + grid;
}

std::string format(const char* f, double v) {
  char text[64];
  std::snprintf(text, sizeof text, f, v);
  return text;
}

/// The devices side by side: one row per case of the main sweep (in the order the first device that has it
/// ran it), per device its rate, time per update, speed against the first listed device and roofline fraction
/// against its own copy runs. `sections` are run_device's results, or {selection, error} for a device that
/// failed. Returns {devices, cases, markdown}.
nlohmann::json compare_devices(const nlohmann::json& sections) {
  std::vector<std::string> order;
  // Per case, per section: the row, or null.
  std::vector<std::vector<const nlohmann::json*>> rows;
  for (std::size_t d = 0; d < sections.size(); ++d) {
    if (!sections[d].contains("results")) continue;
    for (const nlohmann::json& r : sections[d]["results"]) {
      if (r.contains("cost_vs_one_light")) continue;  // the light-count sweep, not a case of the main sweep
      const std::string name = case_name(r);
      auto at = std::find(order.begin(), order.end(), name);
      if (at == order.end()) {
        order.push_back(name);
        rows.emplace_back(sections.size(), nullptr);
        at = order.end() - 1;
      }
      rows[static_cast<std::size_t>(at - order.begin())][d] = &r;
    }
  }

  nlohmann::json devices = nlohmann::json::array();
  std::string md;
  for (const nlohmann::json& s : sections) {
    const std::string label = s["selection"].get<std::string>();
    nlohmann::json d = {{"selection", label},
                        {"device", s.value("device", "")},
                        {"platform", s.value("platform", "")},
                        {"driver", s.value("driver", "")}};
    md += "- " + label + ": " + s.value("device", std::string("?")) + " (" + s.value("platform", std::string("?")) +
          ", driver " + s.value("driver", std::string("?"));
    if (s.contains("error")) {
      d["error"] = s["error"];
      md += "): failed: " + s["error"].get<std::string>() + "\n";
    } else {
      d["copy_gb_per_s"] = s["copy_gb_per_s"];
      md += "), copy " + format("%.1f", s["copy_gb_per_s"].get<double>()) + " GB/s (median of " +
            std::to_string(s["copy_samples"].get<std::size_t>()) + " runs)\n";
    }
    devices.push_back(d);
  }
  const std::string first = sections.empty() ? "" : sections[0]["selection"].get<std::string>();
  md += "\n| case |";
  std::string rule = "|---|";
  for (std::size_t d = 0; d < sections.size(); ++d) {
    const std::string label = sections[d]["selection"].get<std::string>();
    md += " " + label + " Mcell/s | " + label + " ms |" + (d > 0 ? " " + label + " vs " + first + " |" : "") + " " +
          label + " roofline |";
    rule += d > 0 ? "---:|---:|---:|---:|" : "---:|---:|---:|";
  }
  md += "\n" + rule + "\n";

  nlohmann::json cases = nlohmann::json::array();
  for (std::size_t c = 0; c < order.size(); ++c) {
    // Every case has a row on at least one device: the one it was found on.
    const nlohmann::json& any =
        **std::find_if(rows[c].begin(), rows[c].end(), [](const nlohmann::json* r) { return r != nullptr; });
    nlohmann::json row = {
        {"case", order[c]},          {"kernel", any["kernel"]},         {"neighbours", any["neighbours"]},
        {"storage", any["storage"]}, {"visibility", any["visibility"]}, {"grid", any["grid"]}};
    nlohmann::json per_device = nlohmann::json::array();
    md += "| " + order[c] + " |";
    const nlohmann::json* base = rows[c][0];
    for (std::size_t d = 0; d < sections.size(); ++d) {
      const nlohmann::json* r = rows[c][d];
      if (r == nullptr) {
        per_device.push_back(nullptr);
        md += d > 0 ? " - | - | - | - |" : " - | - | - |";
        continue;
      }
      const double rate = (*r)["cell_updates_per_s"].get<double>();
      nlohmann::json e = {{"selection", sections[d]["selection"]},
                          {"cell_updates_per_s", rate},
                          {"seconds_per_update", (*r)["seconds_per_update"]},
                          {"roofline_fraction", (*r)["roofline_fraction"]},
                          {"copy_bytes_per_s", (*r)["copy_bytes_per_s"]},
                          {"ratio_to_first", nullptr}};
      if (base != nullptr) e["ratio_to_first"] = rate / (*base)["cell_updates_per_s"].get<double>();
      md += " " + format("%.1f", rate / 1e6) + " | " + format("%.3f", (*r)["seconds_per_update"].get<double>() * 1e3) +
            " |";
      if (d > 0) md += base != nullptr ? " " + format("%.3gx", e["ratio_to_first"].get<double>()) + " |" : " - |";
      md += " " + format("%.3f", (*r)["roofline_fraction"].get<double>()) + " |";
      per_device.push_back(e);
    }
    md += "\n";
    row["devices"] = per_device;
    cases.push_back(row);
  }
  return {{"devices", devices}, {"cases", cases}, {"markdown", md}};
}

int run(const Options& o) {
  if (o.list_devices) {
    for (const DeviceInfo& d : list_devices()) {
      std::printf("%s %s (%s, driver %s)\n", device_label(d).c_str(), d.name.c_str(), d.platform_name.c_str(),
                  d.driver_version.c_str());
    }
    return 0;
  }
  if (o.devices.empty()) {
    const nlohmann::json out = run_device(
        o, o.platform >= 0 || o.device >= 0 ? DeviceSelection{o.platform, o.device} : env::device_selection(), "");
    if (!o.json.empty()) write_file_atomic(o.json, out.dump(2) + "\n");
    return 0;
  }

  // Several devices, one after the other: a device that fails gets a section with its error and the others
  // still run; the exit status says whether every one ran.
  const std::vector<DeviceInfo> devices = parse_devices(o.devices);
  nlohmann::json sections = nlohmann::json::array();
  bool failed = false;
  for (std::size_t i = 0; i < devices.size(); ++i) {
    const DeviceInfo& d = devices[i];
    const std::string label = device_label(d);
    std::printf("%s=== device %s (%zu of %zu): %s ===\n", i > 0 ? "\n" : "", label.c_str(), i + 1, devices.size(),
                d.name.c_str());
    std::fflush(stdout);
    try {
      sections.push_back(run_device(o, {d.platform_index, d.device_index}, label + " "));
    } catch (const Error& e) {
      std::fprintf(stderr, "irvol-bench: device %s: error: %s\n", label.c_str(), e.what());
      nlohmann::json s = device_json(d);
      s["error"] = e.what();
      sections.push_back(s);
      failed = true;
    }
    std::fflush(stdout);
  }
  const nlohmann::json comparison = compare_devices(sections);
  std::printf(
      "\ndevices side by side (M cell updates/s, ms per update, speed against %s, roofline fraction against "
      "each device's own copy bandwidth):\n\n%s",
      sections[0]["selection"].get<std::string>().c_str(), comparison["markdown"].get<std::string>().c_str());
  if (!o.json.empty()) {
    const nlohmann::json out = {
        {"devices", sections}, {"quick", o.quick}, {"smoke", o.smoke}, {"comparison", comparison}};
    write_file_atomic(o.json, out.dump(2) + "\n");
  }
  return failed ? 1 : 0;
}

}  // namespace
}  // namespace irvol::bench

int main(int argc, char** argv) {
  irvol::bench::Options o;
  CLI::App app{"irvol-bench: dynamic irradiance volume throughput against the device's copy bandwidth and CPU peers"};
  CLI::Option* platform = app.add_option("--platform", o.platform, "OpenCL platform index (see `irvol devices`)")
                              ->check(CLI::NonNegativeNumber);
  CLI::Option* device =
      app.add_option("--device", o.device, "device index within the platform")->check(CLI::NonNegativeNumber);
  app.add_option("--devices", o.devices,
                 "run on each of these devices in turn and compare them: all, or P.D,P.D,... as `irvol devices` "
                 "numbers them")
      ->excludes(platform)
      ->excludes(device);
  app.add_flag("--list-devices", o.list_devices, "print the devices --devices all would run (P.D and name), and exit");
  app.add_flag("--quick", o.quick, "a reduced sweep (about a minute on 2 CPU cores)");
  app.add_flag("--large", o.large, "also 512^3");
  app.add_flag("--smoke", o.smoke,
               "tiny grids and the headline variant only: checks in seconds that the benchmark runs (its figures "
               "say nothing about speed)");
  app.add_option("--json", o.json, "write every figure to this JSON file");
  app.add_option("--only", o.only, "run one section alone: moving-geometry")
      ->check(CLI::IsMember({"moving-geometry"}));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help exits 0 as CLI11 prints it; a real parse error is one line and status 1, as irvol's are.
    if (e.get_exit_code() == 0) return app.exit(e);
    std::fprintf(stderr, "irvol-bench: error: %s (irvol-bench --help lists its options)\n", e.what());
    return 1;
  }
  try {
    return irvol::bench::run(o);
  } catch (const irvol::Error& e) {
    std::fprintf(stderr, "irvol-bench: error: %s\n", e.what());
    return 1;
  }
}
