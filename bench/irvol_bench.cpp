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
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "environment.hpp"
#include "irvol/copy_bandwidth.hpp"
#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "irvol/reference.hpp"
#include "irvol/simulation.hpp"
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
  explicit Progress(int total) : total_(total), terminal_(::isatty(STDERR_FILENO) != 0) {}
  void step(const std::string& what) {
    ++done_;
    if (terminal_) std::fprintf(stderr, "\r\033[K[%d/%d] %s", done_, total_, what.c_str());
  }
  ~Progress() {
    if (terminal_) std::fprintf(stderr, "\r\033[K");
  }

 private:
  int total_;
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
  std::vector<PointLight> lights;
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
std::vector<PointLight> random_lights(const BenchScene& s, int count) {
  std::mt19937 rng(1234);
  std::vector<PointLight> lights;
  std::uniform_int_distribution<std::size_t> cell(0, s.grid.cell_count() - 1);
  while (static_cast<int>(lights.size()) < count) {
    const std::size_t c = cell(rng);
    if (s.solid[c]) continue;
    const int i = static_cast<int>(c % static_cast<std::size_t>(s.grid.dims.x));
    const int j =
        static_cast<int>((c / static_cast<std::size_t>(s.grid.dims.x)) % static_cast<std::size_t>(s.grid.dims.y));
    const int k =
        static_cast<int>(c / (static_cast<std::size_t>(s.grid.dims.x) * static_cast<std::size_t>(s.grid.dims.y)));
    PointLight l;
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
  bool quick = false;
  bool large = false;
  std::string json;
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

int run(const Options& o) {
  Device device =
      Device::open(o.platform >= 0 || o.device >= 0 ? DeviceSelection{o.platform, o.device} : env::device_selection(),
                   env::device_options());
  const DeviceInfo& info = device.info();
  const int big = o.large ? 512 : 256;
  const int repetitions = o.quick ? 3 : 5;
  // The ratio sweeps (light counts, sizes, OpenCL against the peer) take the median of more rounds: their
  // goals have margins of 5 to 20 %, and one round lasts milliseconds.
  const int ratio_rounds = 4 * repetitions + 1;

  std::vector<int> sizes = o.quick ? std::vector<int>{64, 128, 256} : std::vector<int>{32, 64, 128, 256};
  if (o.large) sizes.push_back(512);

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
  Progress progress(static_cast<int>(cases.size() + light_counts.size() + sizes.size() * 4 + 6));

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
      "copy bandwidth (%d^3 float4 buffers): %.2f GB/s at the start; each row's roofline divides by the\n"
      "copy runs interleaved with its own repetitions (the copy GB/s column)\n\n",
      big, copy.median_all() / 1e9);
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
  const int sweep_size = 128;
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

  // Cost per cell across grid sizes, float and half, timed like the light-count sweep in interleaved rounds:
  // the main sweep's rows run seconds to minutes apart, and a shared machine's speed drifts in that time.
  struct SweepCase {
    int size;
    Storage storage;
  };
  std::vector<SweepCase> size_cases;
  for (int size : sizes) {
    if (size < 64 || size > 256) continue;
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
  for (const glm::ivec3 dims : {glm::ivec3(64, 32, 64), glm::ivec3(128, 64, 128)}) {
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
      const int frames = o.quick ? 10 : 30;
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

  // Voxelization of a large generated mesh into 256^3, on the CPU and with OpenCL.
  progress.step("voxelization");
  const Scene mesh = generated_mesh(250000);
  const GridSpec vox_grid = fit_grid(mesh.bounds(), 256);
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

  std::printf("\ncopy bandwidth over the whole run: median %.2f GB/s of %zu runs (%.2f to %.2f)\n",
              copy.median_all() / 1e9, copy.samples(), copy.min_all() / 1e9, copy.max_all() / 1e9);

  if (!o.json.empty()) {
    const double copy_median = copy.median_all();
    const nlohmann::json out = {{"device", info.name},
                                {"platform", info.platform_name},
                                {"driver", info.driver_version},
                                {"compute_units", info.compute_units},
                                {"copy_bytes_per_s", copy_median},
                                {"copy_gb_per_s", copy_median / 1e9},
                                {"copy_samples", copy.samples()},
                                {"copy_gb_per_s_min", copy.min_all() / 1e9},
                                {"copy_gb_per_s_max", copy.max_all() / 1e9},
                                {"quick", o.quick},
                                {"results", results},
                                {"light_sweep", light_sweep},
                                {"size_sweep", size_sweep},
                                {"thesis_workloads", thesis},
                                {"references", references},
                                {"voxelization", voxelization}};
    write_file_atomic(o.json, out.dump(2) + "\n");
  }
  return 0;
}

}  // namespace
}  // namespace irvol::bench

int main(int argc, char** argv) {
  irvol::bench::Options o;
  CLI::App app{"irvol-bench: dynamic irradiance volume throughput against the device's copy bandwidth and CPU peers"};
  app.add_option("--platform", o.platform, "OpenCL platform index (see `irvol devices`)");
  app.add_option("--device", o.device, "device index within the platform");
  app.add_flag("--quick", o.quick, "a reduced sweep (about a minute on 2 CPU cores)");
  app.add_flag("--large", o.large, "also 512^3");
  app.add_option("--json", o.json, "write every figure to this JSON file");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    return irvol::bench::run(o);
  } catch (const irvol::Error& e) {
    std::fprintf(stderr, "irvol-bench: error: %s\n", e.what());
    return 1;
  }
}
