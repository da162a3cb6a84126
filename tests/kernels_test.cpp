// Every kernel variant on every OpenCL device against the plain C++ reference (docs/method.md sections 2 to 4).
//
// Tolerances: float storage 1e-5 and half storage 2e-3, relative to the largest light value. On a CPU device
// (PoCL) the kernels and the reference perform the same float operations in the same order, so they agree
// exactly, except that the kernels flush light below 2^-126 to zero (-cl-denorms-are-zero); GPUs may divide with a few
// ulps of error (OpenCL allows 2.5 ulp), and with half storage such an error can flip one rounding to the neighbouring
// half (2^-11 relative).
#include <gtest/gtest.h>

#include <algorithm>
#include <iostream>
#include <random>

#include "irvol/error.hpp"
#include "irvol/reference.hpp"
#include "irvol/simulation.hpp"
#include "test_scenes.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

double tolerance_for(Storage storage) { return storage == Storage::Half ? 2e-3 : 1e-5; }

std::vector<SimulationParams> all_variants() {
  std::vector<SimulationParams> variants;
  for (KernelKind kernel : {KernelKind::Blur, KernelKind::Contribution, KernelKind::Final}) {
    for (int neighbours : {6, 18, 26}) {
      for (float preservation : {1.0f, 0.93f}) {
        for (Storage storage : {Storage::Float, Storage::Half}) {
          if (kernel == KernelKind::Blur && preservation != 1.0f) continue;  // blur has no f
          SimulationParams p;
          p.kernel = kernel;
          p.neighbours = neighbours;
          p.preservation = preservation;
          p.storage = storage;
          variants.push_back(p);
        }
      }
    }
  }
  return variants;
}

/// The final kernel on the full neighbourhood with the visibility extension, float and half.
std::vector<SimulationParams> visibility_variants() {
  std::vector<SimulationParams> variants;
  for (Storage storage : {Storage::Float, Storage::Half}) {
    SimulationParams p;
    p.kernel = KernelKind::Final;
    p.neighbours = 26;
    p.preservation = 0.95f;
    p.storage = storage;
    p.visibility = true;
    p.visibility_threshold = 0.6f;
    variants.push_back(p);
  }
  return variants;
}

std::string describe(const SimulationParams& p) {
  return to_string(p.kernel) + "/" + std::to_string(p.neighbours) + "/f=" + std::to_string(p.preservation) + "/" +
         to_string(p.storage);
}

IRVOL_DEVICE_TEST_SUITE(Kernels);

TEST_P(Kernels, EveryVariantMatchesReferenceOnRandomMasks) {
  const GridSpec grid = test::unit_grid({13, 11, 9});
  const auto mask = test::random_mask(grid, 0.3, 7);
  const auto lights = test::random_lights(grid, 11);
  {
    Device& device = device_under_test();
    for (const SimulationParams& params : all_variants()) {
      SCOPED_TRACE(device.info().name + " " + describe(params));
      test::Lockstep both(device, grid, mask, params, lights);
      Simulation& sim = both.sim;
      ReferenceSimulation& ref = both.ref;
      // The first update's change is compared too (docs/method.md section 4).
      const float sim_change = sim.step_measuring_change();
      const float ref_change = ref.step_measuring_change();
      EXPECT_NEAR(sim_change, ref_change, tolerance_for(params.storage) * std::max(1.0f, ref_change));
      both.step(59);
      const auto got = sim.download_light();
      const auto want = ref.light_flat();
      ASSERT_EQ(got.size(), want.size());
      EXPECT_LE(test::max_relative_difference(got, want), tolerance_for(params.storage));
      float largest = 0.0f;
      for (float v : want) largest = std::max(largest, v);
      EXPECT_GT(largest, 0.0f) << "the test scene must receive light";
    }
  }
}

// Both shapes of the diffusion kernel, and both ways of reading the light with one cell per work-item, equal the
// reference on every device, whichever the device would choose itself (UpdateVariant): every kernel, the face
// and full neighbourhoods, both storages, with and without preservation, and the visibility extension. A row
// of 13 cells is not a multiple of the 4-cell run, so runs end in single cells too.
TEST_P(Kernels, EveryShapeMatchesReference) {
  const GridSpec grid = test::unit_grid({13, 11, 9});
  const auto mask = test::random_mask(grid, 0.3, 5);
  const auto lights = test::random_lights(grid, 3);
  std::vector<SimulationParams> variants;
  for (const SimulationParams& p : all_variants()) {
    if (p.neighbours != 18) variants.push_back(p);
  }
  for (const SimulationParams& p : visibility_variants()) variants.push_back(p);
  const Device& listed = device_under_test();
  const DeviceSelection selection{listed.info().platform_index, listed.info().device_index};
  struct Shape {
    UpdateShape shape;
    LightReads reads;
    const char* expected;  // in the variant's description
  };
  for (const Shape& shape : {Shape{UpdateShape::Runs, LightReads::Auto, "(runs of 4 cells)"},
                             Shape{UpdateShape::Cells, LightReads::Buffer, "(one cell per work-item)"},
                             Shape{UpdateShape::Cells, LightReads::Image, "light read through images"}}) {
    DeviceOptions options;
    options.update_shape = shape.shape;
    options.light_reads = shape.reads;
    Device device = Device::open(selection, options);
    if (shape.reads == LightReads::Image && !device.info().image_support) {
      std::cout << "[   NOTE   ] " << device.info().name << " has no images: light reads through images not tested\n";
      continue;
    }
    for (const SimulationParams& params : variants) {
      SCOPED_TRACE(to_string(shape.shape) + "/" + to_string(shape.reads) + " " + describe(params) +
                   (params.visibility ? " visibility" : ""));
      test::Lockstep both(device, grid, mask, params, lights);
      EXPECT_NE(both.sim.variant_description().find(shape.expected), std::string::npos)
          << both.sim.variant_description();
      both.step(37);
      const auto got = both.sim.download_light();
      const auto want = both.ref.light_flat();
      ASSERT_EQ(got.size(), want.size());
      EXPECT_LE(test::max_relative_difference(got, want), tolerance_for(params.storage));
      EXPECT_GT(*std::max_element(want.begin(), want.end()), 0.0f) << "the test scene must receive light";
    }
  }
}

// The paths only large grids take on a CPU device: light buffers in huge-page host memory (2 MiB and more)
// and the leading-plane prefetch (light above 32 MiB: 130x128x128 float is 40 MiB), float split into per-core
// slabs on a CPU of several compute units, with a row length that is not a multiple of the 4-cell run (130),
// so the per-cell tail runs as well. Thousands of lights light most of
// the grid within the few updates a CPU reference can afford here. With IRVOL_HUGE_PAGES=0 the same run
// must give the same light, bit for bit.
TEST_P(Kernels, LargeGridsMatchReference) {
  const GridSpec grid = test::unit_grid({130, 128, 128});
  const auto mask = test::random_mask(grid, 0.2, 5);
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<Light> lights(3000);
  for (Light& l : lights) {
    l.position = glm::vec3(u(rng) * 130.0f, u(rng) * 128.0f, u(rng) * 128.0f);
    l.color = glm::vec3(u(rng) * 10.0f, u(rng), u(rng) * 1000.0f);
  }
  {
    Device& device = device_under_test();
    for (Storage storage : {Storage::Float, Storage::Half}) {
      SimulationParams params;
      params.kernel = KernelKind::Contribution;
      params.neighbours = 6;
      params.preservation = 0.95f;
      params.storage = storage;
      test::Lockstep both(device, grid, mask, params, lights);
      both.step(6);
      const auto got = both.sim.download_light();
      EXPECT_LE(test::max_relative_difference(got, both.ref.light_flat()), tolerance_for(storage))
          << device.info().name << " " << to_string(storage);
      std::size_t lit = 0;
      for (float v : got) lit += v > 0.0f ? 1 : 0;
      EXPECT_GT(lit, got.size() / 4) << "most of the grid must receive light for the test to mean anything";

      DeviceOptions no_huge_pages;
      no_huge_pages.huge_pages = false;
      const Device plain_pages =
          Device::open({device.info().platform_index, device.info().device_index}, no_huge_pages);
      Simulation small_pages(plain_pages, grid, mask, params);
      small_pages.set_lights(lights);
      small_pages.reset();
      small_pages.step(6);
      EXPECT_EQ(small_pages.download_light(), got) << "huge pages changed the result";
    }
  }
}

// Each core updating its own planes (CPU devices of several compute units: slabs_for() in
// host/src/sim/update_variant.cpp) must give the light of one launch over the whole grid, bit for bit: every
// variant, and the visibility extension. CoreSlabs::Force splits this small grid,
// which is below the size where the split pays; 13 planes do not divide evenly between the cores.
TEST_P(Kernels, PerCoreSlabsGiveTheWholeDeviceResult) {
  const GridSpec grid = test::unit_grid({21, 10, 13});
  const auto mask = test::random_mask(grid, 0.3, 9);
  const auto lights = test::random_lights(grid, 7);
  std::vector<SimulationParams> variants = all_variants();
  for (const SimulationParams& p : visibility_variants()) variants.push_back(p);
  {
    Device& listed = device_under_test();
    const DeviceSelection selection{listed.info().platform_index, listed.info().device_index};
    const auto open_with = [&](CoreSlabs slabs) {
      DeviceOptions options;
      options.core_slabs = slabs;
      return Device::open(selection, options);
    };
    Device split = open_with(CoreSlabs::Force);
    Device whole = open_with(CoreSlabs::Off);
    for (const SimulationParams& params : variants) {
      SCOPED_TRACE(listed.info().name + " " + describe(params) + (params.visibility ? " visibility" : ""));
      Simulation by_core(split, grid, mask, params);
      Simulation at_once(whole, grid, mask, params);
      if (by_core.update_slabs() < 2) {
        GTEST_SKIP() << "this device does not split an update between cores: a " << listed.info().type << " device of "
                     << listed.info().compute_units << " compute unit(s) without per-core queues (sub-devices)";
      }
      ASSERT_EQ(at_once.update_slabs(), 1);
      for (Simulation* sim : {&by_core, &at_once}) {
        sim->set_lights(lights);
        sim->reset();
      }
      EXPECT_EQ(by_core.step_measuring_change(), at_once.step_measuring_change());
      by_core.step(23);
      at_once.step(23);
      const auto got = by_core.download_light();
      EXPECT_EQ(got, at_once.download_light());
      EXPECT_GT(*std::max_element(got.begin(), got.end()), 0.0f) << "the test scene must receive light";
      if (params.visibility) {
        EXPECT_EQ(by_core.download_visibility(), at_once.download_visibility());
        EXPECT_EQ(by_core.download_nearest(), at_once.download_nearest());
      }
    }
  }
}

TEST_P(Kernels, MovingLightsMatchReference) {
  const GridSpec grid = test::unit_grid({16, 8, 12});
  const auto mask = test::random_mask(grid, 0.2, 3);
  {
    Device& device = device_under_test();
    for (Storage storage : {Storage::Float, Storage::Half}) {
      SimulationParams params;
      params.kernel = KernelKind::Final;
      params.neighbours = 18;
      params.preservation = 0.97f;
      params.storage = storage;
      std::vector<Light> lights = test::random_lights(grid, 5);
      test::Lockstep both(device, grid, mask, params, lights);
      Simulation& sim = both.sim;
      ReferenceSimulation& ref = both.ref;
      for (int move = 0; move < 6; ++move) {
        for (Light& l : lights) l.position += glm::vec3(1.3f, -0.4f, 0.7f);
        both.set_lights(lights);
        both.step(7);
      }
      EXPECT_LE(test::max_relative_difference(sim.download_light(), ref.light_flat()), tolerance_for(storage))
          << device.info().name << " " << to_string(storage);
    }
  }
}

TEST_P(Kernels, SwitchingParametersAtRunTimeMatchesReference) {
  const GridSpec grid = test::unit_grid({10, 10, 10});
  const auto mask = test::random_mask(grid, 0.25, 9);
  const auto lights = test::random_lights(grid, 2);
  {
    Device& device = device_under_test();
    SimulationParams params;
    params.kernel = KernelKind::Contribution;
    test::Lockstep both(device, grid, mask, params, lights);
    Simulation& sim = both.sim;
    ReferenceSimulation& ref = both.ref;
    both.step(10);
    params.kernel = KernelKind::Final;
    params.neighbours = 26;
    params.storage = Storage::Half;
    both.set_params(params);
    both.step(10);
    params.kernel = KernelKind::Blur;
    params.neighbours = 6;
    params.storage = Storage::Float;
    both.set_params(params);
    both.step(10);
    EXPECT_LE(test::max_relative_difference(sim.download_light(), ref.light_flat()), tolerance_for(Storage::Half));
  }
}

TEST(ReferenceKernels, LightPlacementFollowsMethod) {
  GridSpec grid = test::unit_grid({5, 5, 5});
  std::vector<std::uint8_t> mask(grid.cell_count(), 0);
  mask[grid.index(2, 2, 2)] = 1;
  // A light in a solid cell, nearer to the +x face: it moves to (3,2,2).
  Light in_solid = test::light_at_cell({2, 2, 2}, {1, 1, 1});
  in_solid.position.x += 0.4f;
  Light outside;
  outside.position = glm::vec3(7.0f, 1.0f, 1.0f);
  Light not_finite;
  not_finite.position = glm::vec3(NAN, 1.0f, 1.0f);
  const auto placements =
      place_lights(grid, mask, {in_solid, outside, not_finite, test::light_at_cell({0, 0, 0}, {1, 0, 0})});
  ASSERT_EQ(placements.size(), 4u);
  EXPECT_TRUE(placements[0].injected);
  EXPECT_EQ(placements[0].cell, glm::ivec3(3, 2, 2));
  EXPECT_NE(placements[0].note.find("solid"), std::string::npos);
  EXPECT_FALSE(placements[1].injected);
  EXPECT_NE(placements[1].note.find("outside"), std::string::npos);
  EXPECT_FALSE(placements[2].injected);
  EXPECT_TRUE(placements[3].injected);
  EXPECT_EQ(placements[3].cell, glm::ivec3(0, 0, 0));
  EXPECT_TRUE(placements[3].note.empty());

  // Enclosed in solid on every side: nothing to inject into.
  std::vector<std::uint8_t> all_solid(grid.cell_count(), 1);
  const auto none = place_lights(grid, all_solid, {test::light_at_cell({2, 2, 2}, {1, 1, 1})});
  EXPECT_FALSE(none[0].injected);
}

TEST(ReferenceKernels, HeldSourcesHoldSpotsLikePointsAndNoDirectionalLight) {
  GridSpec grid = test::unit_grid({5, 5, 5});
  std::vector<std::uint8_t> mask(grid.cell_count(), 0);
  mask[grid.index(2, 2, 2)] = 1;
  Light spot = test::light_at_cell({1, 1, 1}, {1, 1, 1});
  spot.type = LightType::Spot;
  Light solid_spot = test::light_at_cell({2, 2, 2}, {1, 1, 1});
  solid_spot.type = LightType::Spot;
  Light sun = test::light_at_cell({3, 3, 3}, {1, 1, 1});
  sun.type = LightType::Directional;
  const auto placements = place_lights(grid, mask, {spot, solid_spot, sun});
  ASSERT_EQ(placements.size(), 3u);
  EXPECT_TRUE(placements[0].injected);
  EXPECT_EQ(placements[0].cell, glm::ivec3(1, 1, 1));
  EXPECT_EQ(placements[0].note, "spot light held like a point light: held sources do not model its cone");
  EXPECT_TRUE(placements[1].injected);
  EXPECT_NE(placements[1].note.find("is solid; injected into"), std::string::npos) << placements[1].note;
  EXPECT_NE(placements[1].note.find("; spot light held like a point light"), std::string::npos) << placements[1].note;
  EXPECT_FALSE(placements[2].injected);
  EXPECT_EQ(placements[2].note,
            "directional light has no position; held sources cannot model it (use --sources surfaces)");
  EXPECT_EQ(injection_from(grid, placements).cells.size(), 2u);
}

TEST(ReferenceKernels, InjectionSumsLightsSharingACell) {
  GridSpec grid = test::unit_grid({4, 4, 4});
  std::vector<std::uint8_t> mask(grid.cell_count(), 0);
  const auto placements =
      place_lights(grid, mask,
                   {test::light_at_cell({1, 1, 1}, {1, 2, 3}), test::light_at_cell({1, 1, 1}, {0.5f, 0.5f, 0.5f}),
                    test::light_at_cell({3, 0, 0}, {4, 0, 0})});
  const Injection inj = injection_from(grid, placements);
  ASSERT_EQ(inj.cells.size(), 2u);
  EXPECT_EQ(inj.cells[0], 3);  // sorted by cell index: (3,0,0) first
  EXPECT_EQ(inj.colors[0], glm::vec3(4, 0, 0));
  EXPECT_EQ(inj.cells[1], static_cast<int>(grid.index(1, 1, 1)));
  EXPECT_EQ(inj.colors[1], glm::vec3(1.5f, 2.5f, 3.5f));
}

TEST(ReferenceKernels, HalfRoundingIsNearestEven) {
  EXPECT_EQ(round_to_half(1.0f), 1.0f);
  EXPECT_EQ(round_to_half(1.0f + 1.0f / 4096.0f), 1.0f);                   // below half an ulp (2^-11)
  EXPECT_EQ(round_to_half(1.0f + 1.0f / 2048.0f), 1.0f);                   // tie: to even
  EXPECT_EQ(round_to_half(1.0f + 3.0f / 2048.0f), 1.0f + 2.0f / 1024.0f);  // tie: to even (up)
  EXPECT_EQ(round_to_half(1e6f), 65504.0f);                                // clamped, never infinite
  EXPECT_EQ(round_to_half(std::ldexp(1.0f, -24)), std::ldexp(1.0f, -24));  // smallest subnormal
  EXPECT_EQ(round_to_half(std::ldexp(1.0f, -26)), 0.0f);
  EXPECT_EQ(round_to_half(0.1f), 0.0999755859375f);
}

TEST_P(Kernels, GridTooLargeForTheDeviceIsRefusedBeforeAllocating) {
  {
    Device& device = device_under_test();
    GridSpec grid = test::unit_grid({16384, 16384, 16384});
    try {
      Simulation::check_fits(device, grid, SimulationParams{});
      FAIL() << "a 16384^3 grid must not fit";
    } catch (const UsageError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("MiB"), std::string::npos) << what;
      EXPECT_NE(what.find(device.info().name), std::string::npos) << what;
    }
  }
}

}  // namespace
}  // namespace irvol
