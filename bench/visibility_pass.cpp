// Measures what the cell visibility extension costs: updates with it (the visibility pass, then the diffusion
// scaled by V') against the plain diffusion, in one run.
// Usage: irvol-bench-visibility [--platform P --device D] [N ...]  (grid sizes, default 64 128)
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>

#include "environment.hpp"
#include "irvol/error.hpp"
#include "irvol/simulation.hpp"

namespace {

/// Median seconds per update over `repetitions` timed runs of `updates` updates, after a warm-up run.
double seconds_per_update(irvol::Simulation& sim, int updates, int repetitions) {
  sim.step(updates);
  sim.finish();
  std::vector<double> times;
  for (int r = 0; r < repetitions; ++r) {
    const auto start = std::chrono::steady_clock::now();
    sim.step(updates);
    sim.finish();
    times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / updates);
  }
  std::sort(times.begin(), times.end());
  return times[times.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  try {
    irvol::DeviceSelection selection = irvol::env::device_selection();
    std::vector<int> sizes;
    for (int i = 1; i < argc; ++i) {
      if (std::strcmp(argv[i], "--platform") == 0 && i + 1 < argc) {
        selection.platform = std::atoi(argv[++i]);
      } else if (std::strcmp(argv[i], "--device") == 0 && i + 1 < argc) {
        selection.device = std::atoi(argv[++i]);
      } else {
        sizes.push_back(std::atoi(argv[i]));
      }
    }
    if (sizes.empty()) sizes = {64, 128};
    irvol::Device device = irvol::Device::open(selection, irvol::env::device_options());
    std::printf("device: %s (%s)\n", device.info().name.c_str(), device.info().driver_version.c_str());
    std::printf("%6s %8s %14s %16s %10s\n", "grid", "storage", "plain ms", "visibility ms", "vis/plain");
    for (int n : sizes) {
      irvol::GridSpec grid;
      grid.dims = glm::ivec3(n);
      grid.cell_size = 1.0f;
      // A wall with a door across the middle, and lights on one side, so that shadows exist.
      std::vector<std::uint8_t> solid(grid.cell_count(), 0);
      for (int k = 0; k < n; ++k)
        for (int j = 0; j < n; ++j)
          if (!(j > n / 3 && j < n / 2 && k > n / 3 && k < n / 2)) solid[grid.index(n / 2, j, k)] = 1;
      std::vector<irvol::Light> lights;
      for (int l = 0; l < 16; ++l) {
        irvol::Light light;
        const auto size = static_cast<float>(n);
        light.position = glm::vec3(1.5f + static_cast<float>(l % 4) * size / 10.0f,
                                   2.5f + static_cast<float>(l / 4) * size / 5.0f, size / 2.0f);
        light.color = glm::vec3(1.0f);
        lights.push_back(light);
      }
      for (irvol::Storage storage : {irvol::Storage::Float, irvol::Storage::Half}) {
        irvol::SimulationParams params;
        params.kernel = irvol::KernelKind::Final;
        params.neighbours = 6;
        params.storage = storage;
        double seconds[2] = {};
        for (int variant = 0; variant < 2; ++variant) {
          params.visibility = variant == 1;
          irvol::Simulation sim(device, grid, solid, params);
          sim.set_lights(lights);
          sim.reset();
          seconds[variant] = seconds_per_update(sim, n >= 128 ? 10 : 40, 5);
        }
        std::printf("%4d^3 %8s %14.3f %16.3f %10.2f\n", n, irvol::to_string(storage).c_str(), seconds[0] * 1e3,
                    seconds[1] * 1e3, seconds[1] / seconds[0]);
      }
    }
    return 0;
  } catch (const irvol::Error& e) {
    std::fprintf(stderr, "irvol-bench-visibility: error: %s\n", e.what());
    return 1;
  }
}
