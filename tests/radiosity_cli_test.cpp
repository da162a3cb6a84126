// `irvol radiosity` and `irvol compare` run as a user would: patches.csv read back and checked independently
// (energy balance, the point-light law), report.json and the pictures, and clear refusals.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "test_support.hpp"

namespace irvol {
namespace {

namespace fs = std::filesystem;

test::CommandResult run(const std::string& arguments) {
  return test::run_command(std::string(IRVOL_EXE) + " " + arguments, 600);
}

nlohmann::json read_json(const fs::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

/// patches.csv as named columns of numbers; checks the header is the documented one.
std::vector<std::vector<double>> read_patches(const fs::path& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line,
            "id,cx,cy,cz,nx,ny,nz,area,albedo_r,albedo_g,albedo_b,irradiance_r,irradiance_g,irradiance_b,direct_r,"
            "direct_g,direct_b,emitted_r,emitted_g,emitted_b");
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<double> row;
    std::stringstream cells(line);
    std::string cell;
    while (std::getline(cells, cell, ',')) row.push_back(std::stod(cell));
    EXPECT_EQ(row.size(), 20u) << line;
    rows.push_back(row);
  }
  return rows;
}

enum Column { Id, Cx, Cy, Cz, Nx, Ny, Nz, Area, AlbedoR, IrradianceR = 11, DirectR = 14, EmittedR = 17 };

TEST(RadiosityCli, ClosedCorridorBalancesEmittedAndAbsorbedPowerFromTheCsv) {
  const test::TempDir root("radiosity-corridor");
  const fs::path dir = root.path() / "out";
  // At 1 % of the emitted power unshot (the balance allows for what is unshot): the default 0.1 % takes twice as long.
  const test::CommandResult r = run("radiosity builtin:corridor --tolerance 0.01 --out " + dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("patches"), std::string::npos) << r.output;
  const auto rows = read_patches(dir / "patches.csv");
  const nlohmann::json info = read_json(dir / "radiosity.json");
  ASSERT_EQ(rows.size(), info["patches"].get<std::size_t>());
  ASSERT_TRUE(info["converged"].get<bool>());

  double emitted = 0.0;
  for (const auto& light : info["lights"]) {
    for (int c = 0; c < 3; ++c) emitted += 4.0 * M_PI * light["intensity"][c].get<double>();
  }
  double absorbed = 0.0, direct = 0.0;
  for (const auto& row : rows) {
    for (int c = 0; c < 3; ++c) {
      ASSERT_TRUE(std::isfinite(row[IrradianceR + c]) && row[IrradianceR + c] >= 0.0);
      EXPECT_LE(row[DirectR + c], row[IrradianceR + c] * (1.0 + 1e-6));
      absorbed += row[Area] * (1.0 - row[AlbedoR + c]) * row[IrradianceR + c];
      direct += row[Area] * row[DirectR + c];
    }
  }
  const double unshot = info["unshotPower"].get<double>();
  EXPECT_NEAR(unshot / emitted, info["unshotFraction"].get<double>(), 1e-9);
  // Every light's power lands on the walls of a closed scene. Measured at the default patch size: direct
  // 99.97 % of the emitted, absorbed plus unshot 96.8 % (the rest is lost at shadow edges and where walls
  // meet, sub-triangles straddling the line). Coarser patches lose more: at --patch-size 1.2, 98.9 % and 91.7 %.
  EXPECT_NEAR(direct / emitted, 1.0, 0.002);
  EXPECT_GT((absorbed + unshot) / emitted, 0.95);
  EXPECT_LT((absorbed + unshot) / emitted, 1.005);
}

// The point light that stood in for the Cornell box's emissive quad (8.8 mm under its centre), given with
// --light: the quad is coplanar with the ceiling, so the ceiling's direct light is the point light's alone.
TEST(RadiosityCli, CeilingPatchesGetTheInverseSquareLawFromAPointLight) {
  const test::TempDir root("radiosity-cornell");
  const fs::path dir = root.path() / "out";
  const test::CommandResult r = run(
      "radiosity builtin:cornell --light 278,540,279.5,18.387,10.9873,2.75357 --patch-size 60 --max-shots 0 --out " +
      dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = read_patches(dir / "patches.csv");
  const nlohmann::json info = read_json(dir / "radiosity.json");
  EXPECT_EQ(info["shots"].get<int>(), 0);
  const auto& light = info["lights"][0];
  const double lx = light["position"][0], ly = light["position"][1], lz = light["position"][2];
  const double intensity = light["intensity"][0];
  int checked = 0;
  for (const auto& row : rows) {
    if (row[Ny] > -0.999) continue;  // the ceiling faces down; nothing stands between it and the light
    const double dx = lx - row[Cx], dy = ly - row[Cy], dz = lz - row[Cz];
    const double r2 = dx * dx + dy * dy + dz * dz;
    if (std::sqrt(r2) < 150.0) continue;  // near the light the patch-mean differs from the centre value
    const double expected = intensity * (-dy / std::sqrt(r2)) / r2;
    EXPECT_NEAR(row[DirectR], expected, 0.05 * expected) << "patch " << row[Id];
    // Without shots there is only direct light.
    EXPECT_EQ(row[DirectR], row[IrradianceR]);
    ++checked;
  }
  EXPECT_GT(checked, 20);
}

// The Cornell box's own light, its emissive quad: the emitted power read back from patches.csv (emitted
// exitance times area) is radiosity.json's, pi L times 130 x 105 mm; the floor gets direct light.
TEST(RadiosityCli, CornellEmitterPowerIsReadBackFromTheCsv) {
  const test::TempDir root("radiosity-cornell-emitter");
  const fs::path dir = root.path() / "out";
  const test::CommandResult r = run("radiosity builtin:cornell --patch-size 100 --max-shots 0 --out " + dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = read_patches(dir / "patches.csv");
  const nlohmann::json info = read_json(dir / "radiosity.json");
  EXPECT_TRUE(info["lights"].empty());
  EXPECT_GT(info["emitterShots"].get<int>(), 0);
  double emitted = 0.0, emitter_area = 0.0, floor_direct = 0.0;
  int emitters = 0;
  for (const auto& row : rows) {
    if (row[EmittedR] > 0.0) {
      ++emitters;
      emitter_area += row[Area];
      EXPECT_NEAR(row[Ny], -1.0, 1e-6);  // facing down
    }
    for (int c = 0; c < 3; ++c) emitted += row[Area] * row[EmittedR + c];
    if (row[Ny] > 0.999 && row[Cy] < 1.0) floor_direct += row[Area] * row[DirectR];
  }
  EXPECT_EQ(emitters, info["emissivePatches"].get<int>());
  EXPECT_NEAR(emitter_area, 130.0 * 105.0, 1e-3 * 130.0 * 105.0);
  const double expected = M_PI * (18.387 + 10.9873 + 2.75357) * 130.0 * 105.0;
  EXPECT_NEAR(emitted, expected, 1e-5 * expected);
  EXPECT_NEAR(info["emittedPower"].get<double>(), expected, 1e-5 * expected);
  EXPECT_GT(floor_direct, 0.0);
}

TEST(RadiosityCli, CompareWritesTheReportTableAndPictures) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const test::TempDir root("radiosity-compare");
  const fs::path dir = root.path() / "out";
  const test::CommandResult r =
      run("compare builtin:cornell --resolution 24 --patch-size 120 --variants final,visibility "
          "--width 64 --height 48 --path-samples 16 --out " +
          dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("rRMSE"), std::string::npos) << r.output;
  const nlohmann::json report = read_json(dir / "report.json");
  ASSERT_EQ(report["variants"].size(), 2u);
  EXPECT_EQ(report["variants"][0]["name"], "final");
  EXPECT_EQ(report["variants"][1]["visibility"], true);
  for (const auto& variant : report["variants"]) {
    for (const char* lookup : {"plain", "normalAware"}) {
      const auto& m = variant["lookups"][lookup];
      ASSERT_TRUE(m["relativeRmse"].is_number()) << variant["name"] << " " << lookup;
      EXPECT_GT(m["scale"].get<double>(), 0.0);
      EXPECT_GE(m["relativeRmse"].get<double>(), 0.0);
      EXPECT_LE(std::fabs(m["correlation"].get<double>()), 1.0 + 1e-9);
      EXPECT_GT(m["unlitPatches"].get<int>(), 0);  // the blocks' shadowed sides
    }
    for (const auto& picture : variant["pictures"]) EXPECT_TRUE(fs::exists(dir / picture.get<std::string>()));
  }
  EXPECT_TRUE(fs::exists(dir / "radiosity.png"));
  EXPECT_TRUE(fs::exists(dir / "patches.csv"));
  // Against the path tracer: radiosity's indirect and full pictures, face by face; the lights model has no indirect
  // image of its own, only its full one.
  EXPECT_NE(r.output.find("against path tracer"), std::string::npos) << r.output;
  const auto& traced = report["pathTracer"];
  ASSERT_TRUE(traced.is_object()) << report.dump(1);
  EXPECT_EQ(traced["samples"], 16);
  EXPECT_GT(traced["relativeError"].get<double>(), 0.0);
  for (const char* part : {"indirect", "full"}) {
    const auto& m = traced["radiosity"][part];
    ASSERT_TRUE(m["relativeRmse"].is_number()) << part;
    EXPECT_GT(m["blocks"].get<int>(), 20) << part;
    EXPECT_GT(m["correlation"].get<double>(), 0.5) << part;
    EXPECT_NEAR(m["meanRatio"].get<double>(), 1.0, 0.25) << part;
    EXPECT_LE(m["relativeRmseDenoised"].get<double>(), m["relativeRmse"].get<double>()) << part;
  }
  // At 64 x 48 pixels few faces have the 8 blocks a face's figures need; each is named by its node.
  const auto& faces = traced["radiosity"]["full"]["faces"];
  EXPECT_GE(faces.size(), 2u) << faces.dump(1);
  for (const auto& face : faces) {
    const std::string name = face["name"].get<std::string>();
    EXPECT_TRUE(name.rfind("room, ", 0) == 0 || name.rfind("short block, ", 0) == 0 ||
                name.rfind("tall block, ", 0) == 0)
        << name;
    EXPECT_GE(face["blocks"].get<int>(), 8);
  }
  for (const auto& variant : report["variants"]) {
    EXPECT_TRUE(variant["againstPathTracer"]["indirect"].is_null());
    EXPECT_TRUE(variant["againstPathTracer"]["full"]["relativeRmse"].is_number());
    const double flip = variant["againstPathTracer"]["flip"].get<double>();
    EXPECT_GT(flip, 0.0);
    EXPECT_LT(flip, 1.0);
    EXPECT_TRUE(fs::exists(dir / ("pathtrace-" + variant["name"].get<std::string>() + ".png")));
    EXPECT_TRUE(fs::exists(dir / ("flip-" + variant["name"].get<std::string>() + ".png")));
  }
  EXPECT_TRUE(fs::exists(dir / "pathtrace.png"));
  // The side-by-side picture: three 64-pixel panels and two 4-pixel gaps (PNG width at bytes 16..19).
  std::ifstream png(dir / "compare-final.png", std::ios::binary);
  unsigned char header[24] = {};
  png.read(reinterpret_cast<char*>(header), 24);
  const unsigned width = (header[16] << 24) | (header[17] << 16) | (header[18] << 8) | header[19];
  const unsigned height = (header[20] << 24) | (header[21] << 16) | (header[22] << 8) | header[23];
  EXPECT_EQ(width, 3u * 64u + 8u);
  EXPECT_EQ(height, 48u);
}

// Two rooms joined by a door (tests/scenes/two-rooms.gltf, scripts/make-rooms.py), the light in room A: room B is lit
// only through the door. The gather's indirect picture against the path tracer's, as compare measures it: the whole
// within 5 % (the goal for every room) and every face of either room within 10 %. Measured at these settings: the whole
// 1.009, the faces 0.97 to 1.04 (one mean surface cell per edge and rays from 0.75 cells off the walls: 1.087, and
// room B's faces 1.13 to 1.22).
TEST(RadiosityCli, RoomLitOnlyThroughADoorGetsThePathTracersIndirectLight) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const test::TempDir root("radiosity-door");
  const fs::path dir = root.path() / "out";
  const fs::path scene = fs::path(IRVOL_SOURCE_DIR) / "tests" / "scenes" / "two-rooms.gltf";
  const test::CommandResult r =
      run("compare " + scene.string() +
          " --variants gather --resolution 48 --patch-size 1 --tolerance 0.01 --width 96 --height 96 "
          "--path-samples 128 --camera 4.1,12,2,4.1,0,2.01 --fov 45 --out " +
          dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json report = read_json(dir / "report.json");
  const auto& indirect = report["variants"][0]["againstPathTracer"]["indirect"];
  ASSERT_TRUE(indirect.is_object()) << report.dump(1);
  EXPECT_NEAR(indirect["meanRatio"].get<double>(), 1.0, 0.05);
  int room_b_faces = 0;
  for (const auto& face : indirect["faces"]) {
    const std::string name = face["name"].get<std::string>();
    room_b_faces += name.rfind("room B, ", 0) == 0;
    EXPECT_NEAR(face["meanRatio"].get<double>(), 1.0, 0.10) << name;
  }
  EXPECT_GE(room_b_faces, 3) << indirect["faces"].dump(1);
}

TEST(RadiosityCli, BadRequestsFailWithAMessage) {
  const test::TempDir root("radiosity-bad");
  const fs::path dir = root.path() / "out";
  struct Case {
    std::string arguments;
    std::string message;
  };
  const Case cases[] = {
      {"radiosity --patch-size -1 --out " + dir.string(), "--patch-size"},
      {"radiosity --tolerance 2 --out " + dir.string(), "--tolerance"},
      {"radiosity --samples 0 --out " + dir.string(), "--samples"},
      {"radiosity builtin:cornell", "--out"},
      {"radiosity /nonexistent/scene.gltf --out " + dir.string(), "/nonexistent/scene.gltf"},
      {"radiosity --light 1,2,3 --out " + dir.string(), "--light"},
      {"radiosity --patch-size 0.01 --out " + dir.string(), "patches"},
      {"compare --variants final,bogus --out " + dir.string(), "bogus"},
      {"compare --variants final,final --out " + dir.string(), "twice"},
      {"compare --width 2 --out " + dir.string(), "--width"},
      {"compare --block 0 --out " + dir.string(), "--block"},
      {"compare --path-samples -1 --out " + dir.string(), "--path-samples"},
  };
  for (const Case& c : cases) {
    const test::CommandResult r = run(c.arguments);
    EXPECT_EQ(r.exit_code, 1) << c.arguments << "\n" << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.arguments << "\n" << r.output;
  }
}

}  // namespace
}  // namespace irvol
