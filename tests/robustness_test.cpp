// Robustness: hostile files and impossible requests run against `irvol simulate` and `irvol render` as
// a user would (a clear one-line message, exit status 1, within seconds, earlier output untouched, no file read
// outside the scene's folder); the same scene at 1e-6 and 1e6 units; 10,000 updates of HDR light in float and
// half storage; device failures injected through the device layer. The hostile files are generated here, at run
// time, into a temporary directory.
#include <gtest/gtest.h>

#include <unistd.h>
#include <iostream>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cl/device_impl.hpp"
#include "irvol/error.hpp"
#include "irvol/reference.hpp"
#include "irvol/scene.hpp"
#include "irvol/simulation.hpp"
#include "irvol/voxelize.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Hang guards, not timings (speed is the benchmark's): a refusal takes about a second, a run of work up to a
// minute on an idle 2-core machine; the limits leave room for a loaded CI machine and the sanitizer build.
constexpr int kRefusalTimeoutSeconds = 120;
constexpr int kWorkTimeoutSeconds = 600;

using test::CommandResult;

/// Runs irvol with `arguments` under a time limit, with `environment` ("A=1 B=2") added to its environment.
CommandResult run(const std::string& arguments, const std::string& environment = "",
                  int timeout_seconds = kRefusalTimeoutSeconds) {
  return test::run_command("env " + environment + " " + std::string(IRVOL_EXE) + " " + arguments, timeout_seconds);
}

/// Runs irvol on work expected to succeed, under the longer limit.
CommandResult run_work(const std::string& arguments, const std::string& environment = "") {
  return run(arguments, environment, kWorkTimeoutSeconds);
}

/// Checks a refusal: finished in time, exit status 1 (not a crash, not a sanitizer's), every `expected` piece
/// of text in the output, and no sanitizer report.
void expect_refusal(const CommandResult& r, const std::string& what, const std::vector<std::string>& expected) {
  EXPECT_FALSE(r.timed_out()) << what << ": did not finish within " << kRefusalTimeoutSeconds << " s\n" << r.output;
  EXPECT_EQ(r.exit_code, 1) << what << "\n" << r.output;
  for (const std::string& e : expected) {
    EXPECT_NE(r.output.find(e), std::string::npos) << what << ": expected '" << e << "' in:\n" << r.output;
  }
  for (const char* report : {"runtime error:", "AddressSanitizer", "LeakSanitizer", "terminate called"}) {
    EXPECT_EQ(r.output.find(report), std::string::npos) << what << ": " << report << "\n" << r.output;
  }
  EXPECT_NE(r.output.find("irvol: error: "), std::string::npos) << what << "\n" << r.output;
}

using irvol::test::TempDir;

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

/// Every file under `dir` with its content.
std::map<std::string, std::string> snapshot(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.is_regular_file()) files[fs::relative(entry.path(), dir).string()] = read_file(entry.path());
  }
  return files;
}

// ---------------------------------------------------------------------------------------------------------------
// Hostile files

template <typename T>
void append(std::string& bytes, T value) {
  char raw[sizeof(T)];
  std::memcpy(raw, &value, sizeof(T));
  bytes.append(raw, sizeof(T));
}

/// Three float positions then three uint16 indices, padded to 44 bytes.
std::string triangle_bin(const std::vector<float>& positions = {0, 0, 0, 1, 0, 0, 0, 1, 0},
                         const std::vector<std::uint16_t>& indices = {0, 1, 2}) {
  std::string bytes;
  for (float p : positions) append(bytes, p);
  for (std::uint16_t i : indices) append(bytes, i);
  while (bytes.size() % 4 != 0) bytes.push_back('\0');
  return bytes;
}

/// A valid one-triangle glTF reading `uri` (empty: the GLB's BIN chunk).
json triangle_json(const std::string& uri = "tri.bin") {
  json gltf = {
      {"asset", {{"version", "2.0"}}},
      {"scene", 0},
      {"scenes", json::array({{{"nodes", {0}}}})},
      {"nodes", json::array({{{"mesh", 0}}})},
      {"meshes", json::array({{{"primitives", json::array({{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}})}}})},
      {"accessors", json::array({{{"bufferView", 0}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}},
                                 {{"bufferView", 1}, {"componentType", 5123}, {"count", 3}, {"type", "SCALAR"}}})},
      {"bufferViews", json::array({{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 36}},
                                   {{"buffer", 0}, {"byteOffset", 36}, {"byteLength", 6}}})},
      {"buffers", json::array({{{"byteLength", 44}}})},
  };
  if (!uri.empty()) gltf["buffers"][0]["uri"] = uri;
  return gltf;
}

std::string glb(std::string json_text, std::string bin) {
  while (json_text.size() % 4 != 0) json_text.push_back(' ');
  while (bin.size() % 4 != 0) bin.push_back('\0');
  std::string out;
  append(out, std::uint32_t{0x46546C67});
  append(out, std::uint32_t{2});
  append(out, static_cast<std::uint32_t>(12 + 8 + json_text.size() + (bin.empty() ? 0 : 8 + bin.size())));
  append(out, static_cast<std::uint32_t>(json_text.size()));
  append(out, std::uint32_t{0x4E4F534A});
  out += json_text;
  if (!bin.empty()) {
    append(out, static_cast<std::uint32_t>(bin.size()));
    append(out, std::uint32_t{0x004E4942});
    out += bin;
  }
  return out;
}

json with_light(json gltf, const json& light) {
  gltf["extensionsUsed"] = {"KHR_lights_punctual"};
  gltf["extensions"] = {{"KHR_lights_punctual", {{"lights", json::array({light})}}}};
  gltf["nodes"].push_back(
      {{"translation", {0.25, 0.25, 0.1}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
  gltf["scenes"][0]["nodes"].push_back(1);
  return gltf;
}

struct HostileCase {
  std::string file;                   ///< the scene file, inside the scene folder
  std::vector<std::string> expected;  ///< pieces of the message (the file name is checked besides)
};

/// Writes every hostile scene into `scene_dir` (with the files they share) and returns the cases.
std::vector<HostileCase> write_hostile_scenes(const fs::path& root) {
  const fs::path scene_dir = root / "scenes";
  fs::create_directories(scene_dir);
  auto write = [&](const fs::path& path, const std::string& bytes) {
    fs::create_directories(path.parent_path());
    std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  };
  auto scene = [&](const std::string& name, const json& gltf) { write(scene_dir / name, gltf.dump()); };
  std::vector<HostileCase> cases;

  write(scene_dir / "tri.bin", triangle_bin());
  // A valid buffer outside the scene folder: reading it would be reading outside.
  write(root / "outside" / "tri.bin", triangle_bin());

  // Containers and JSON.
  const std::string good_glb = glb(triangle_json("").dump(), triangle_bin());
  write(scene_dir / "truncated.glb", good_glb.substr(0, good_glb.size() - 20));
  cases.push_back({"truncated.glb", {"GLB container: truncated: header declares"}});
  write(scene_dir / "short.glb", good_glb.substr(0, 7));
  cases.push_back({"short.glb", {"GLB container: truncated: 7 bytes, shorter than the 12-byte header"}});
  std::string bad_magic = good_glb;
  bad_magic[0] = 'X';
  write(scene_dir / "magic.glb", bad_magic);
  cases.push_back({"magic.glb", {"GLB container: magic is not 'glTF'"}});
  std::string bin_overrun = good_glb;
  const std::uint32_t huge_chunk = 0x7fffffff;
  const std::size_t bin_header = 20 + ((triangle_json("").dump().size() + 3) / 4) * 4;
  std::memcpy(&bin_overrun[bin_header], &huge_chunk, 4);
  write(scene_dir / "binchunk.glb", bin_overrun);
  cases.push_back({"binchunk.glb", {"GLB container: chunk at byte", "exceeds the declared length"}});
  write(scene_dir / "notjson.gltf", "this is not JSON {");
  cases.push_back({"notjson.gltf", {"glTF parse error (tinygltf)", "parse error"}});
  write(scene_dir / "array.gltf", "[1, 2, 3]");
  cases.push_back({"array.gltf", {"Root element is not a JSON object"}});
  write(scene_dir / "notgltf.gltf", R"({"type": "FeatureCollection", "features": []})");
  cases.push_back({"notgltf.gltf", {"\"asset\" object not found"}});
  write(scene_dir / "emptyfile.gltf", "");
  cases.push_back({"emptyfile.gltf", {"glTF parse error"}});
  write(scene_dir / "deepjson.gltf",
        R"({"asset": {"version": "2.0"}, "extras": )" + std::string(5000, '[') + std::string(5000, ']') + "}");
  cases.push_back({"deepjson.gltf", {"JSON nests deeper than 128 levels"}});
  fs::create_directories(scene_dir / "folder.gltf");
  cases.push_back({"folder.gltf", {"cannot open glTF file: not a regular file"}});

  // Ranges.
  json g = triangle_json();
  g["accessors"][0]["count"] = 100;
  scene("count.gltf", g);
  cases.push_back(
      {"count.gltf", {"accessors[0]: count 100 x 12 bytes (byteOffset 0) exceeds bufferView 0 (36 bytes)"}});
  g = triangle_json();
  g["accessors"][1]["count"] = 4294967299ULL;  // does not fit 32 bits
  scene("count32.gltf", g);
  cases.push_back({"count32.gltf", {"accessors[1]: count 4294967299 x 2 bytes", "exceeds bufferView 1 (6 bytes)"}});
  g = triangle_json();
  g["accessors"][0]["count"] = 4611686018427387905ULL;  // (count - 1) x 12 overflows 64 bits
  scene("count64.gltf", g);
  cases.push_back({"count64.gltf", {"accessors[0]: count 4611686018427387905 x 12 bytes overflows 64-bit arithmetic"}});
  g = triangle_json();
  g["accessors"][0]["byteOffset"] = 40;
  scene("offset.gltf", g);
  cases.push_back({"offset.gltf", {"accessors[0]: count 3 x 12 bytes (byteOffset 40) exceeds bufferView 0"}});
  g = triangle_json();
  g["bufferViews"][0]["byteLength"] = 1000;
  scene("view.gltf", g);
  cases.push_back({"view.gltf", {"bufferViews[0]: byteOffset 0 + byteLength 1000 exceeds buffer 0 (44 bytes)"}});
  write(scene_dir / "index.bin", triangle_bin({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 7}));
  scene("index.gltf", triangle_json("index.bin"));
  cases.push_back(
      {"index.gltf",
       {"meshes[0].primitives[0].indices: accessors[1] element 2 is vertex 7, but POSITION has 3 vertices"}});
  g = triangle_json();
  g["accessors"][0]["bufferView"] = 9;
  scene("noview.gltf", g);
  cases.push_back({"noview.gltf", {"accessors[0].bufferView: bufferView 9 does not exist (2 bufferViews)"}});

  // Files: escaping, absolute, URL, missing, a link out of the folder.
  scene("escape.gltf", triangle_json("../../../../../../etc/passwd"));
  cases.push_back({"escape.gltf", {"buffers[0]: URI '../../../../../../etc/passwd' refused: it resolves outside"}});
  scene("sibling.gltf", triangle_json("../outside/tri.bin"));
  cases.push_back({"sibling.gltf", {"buffers[0]: URI '../outside/tri.bin' refused: it resolves outside"}});
  fs::create_symlink(root / "outside" / "tri.bin", scene_dir / "link.bin");
  scene("symlink.gltf", triangle_json("link.bin"));
  cases.push_back({"symlink.gltf", {"buffers[0]: URI 'link.bin' refused: it resolves outside"}});
  scene("absolute.gltf", triangle_json("/etc/passwd"));
  cases.push_back({"absolute.gltf", {"buffers[0]: URI '/etc/passwd'"}});
  scene("url.gltf", triangle_json("file:///etc/passwd"));
  cases.push_back({"url.gltf", {"buffers[0]: URI 'file:///etc/passwd' is not a relative file path"}});
  scene("missing.gltf", triangle_json("nothere.bin"));
  cases.push_back({"missing.gltf", {"buffers[0]: URI 'nothere.bin': buffer file not found"}});

  // Node hierarchies.
  g = triangle_json();
  g["nodes"] = json::array({{{"mesh", 0}, {"children", {1}}}, {{"children", {0}}}});
  scene("cycle.gltf", g);
  cases.push_back({"cycle.gltf", {"nodes[0]: node cycle: the node is its own ancestor"}});
  g.erase("scene");
  g.erase("scenes");
  scene("cycle_noscene.gltf", g);
  cases.push_back({"cycle_noscene.gltf", {"is part of a node cycle"}});
  g = triangle_json();
  g["nodes"] = json::array();
  for (int n = 0; n < 3000; ++n) g["nodes"].push_back(n + 1 < 3000 ? json{{"children", {n + 1}}} : json{{"mesh", 0}});
  scene("deep.gltf", g);
  cases.push_back({"deep.gltf", {"node hierarchy is deeper than 1024 levels"}});

  // Coordinates and light values.
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  write(scene_dir / "nan.bin", triangle_bin({0, 0, 0, nan, 0, 0, 0, 1, 0}));
  scene("nan.gltf", triangle_json("nan.bin"));
  cases.push_back({"nan.gltf", {"meshes[0].primitives[0].attributes.POSITION: accessors[0] element 1 is not finite"}});
  write(scene_dir / "inf.bin", triangle_bin({0, 0, 0, 1, 0, 0, 0, -inf, 0}));
  scene("inf.gltf", triangle_json("inf.bin"));
  cases.push_back({"inf.gltf", {"accessors[0] element 2 is not finite"}});
  write(scene_dir / "huge.bin", triangle_bin({3e38f, 0, 0, -3e38f, 0, 0, 0, 3e38f, 0}));
  scene("huge.gltf", triangle_json("huge.bin"));
  cases.push_back({"huge.gltf", {"attributes.POSITION: vertex 0 lies at (3", "beyond 1e30"}});
  g = triangle_json();
  g["nodes"][0]["scale"] = {1e13, 1, 1};
  scene("scale.gltf", g);
  cases.push_back({"scale.gltf", {"nodes[0].scale: has a non-finite or absurd value"}});
  g = triangle_json();
  g["nodes"] =
      json::array({{{"scale", {1e8, 1e8, 1e8}}, {"children", {1}}}, {{"scale", {1e8, 1e8, 1e8}}, {"mesh", 0}}});
  scene("scale_product.gltf", g);
  cases.push_back({"scale_product.gltf", {"nodes[1]: world transform is non-finite or absurd"}});
  scene("hot_light.gltf", with_light(triangle_json(), {{"type", "point"}, {"intensity", 1e300}}));
  cases.push_back({"hot_light.gltf", {"extensions.KHR_lights_punctual.lights[0]: colour x intensity overflows"}});
  scene("negative_light.gltf", with_light(triangle_json(), {{"type", "point"}, {"intensity", -1}}));
  cases.push_back({"negative_light.gltf", {"lights[0].intensity: must be finite and non-negative"}});
  scene("big_color.gltf", with_light(triangle_json(), {{"type", "point"}, {"color", {1e39, 1, 1}}}));
  cases.push_back({"big_color.gltf", {"lights[0]"}});
  scene("spherical_light.gltf", with_light(triangle_json(), {{"type", "spherical"}}));
  cases.push_back({"spherical_light.gltf", {"lights[0].type: \"spherical\" is not a light type irvol knows"}});
  scene("no_range.gltf", with_light(triangle_json(), {{"type", "point"}, {"range", 0}}));
  cases.push_back({"no_range.gltf", {"lights[0].range: must be positive and finite"}});
  scene("closed_cone.gltf",
        with_light(triangle_json(), {{"type", "spot"}, {"spot", {{"innerConeAngle", 0.5}, {"outerConeAngle", 0.5}}}}));
  cases.push_back({"closed_cone.gltf", {"lights[0].spot.outerConeAngle: is 0.5; it must be greater than"}});
  scene("wide_cone.gltf", with_light(triangle_json(), {{"type", "spot"}, {"spot", {{"outerConeAngle", 2}}}}));
  cases.push_back({"wide_cone.gltf", {"lights[0].spot.outerConeAngle", "at most pi/2"}});
  scene("inner_cone.gltf", with_light(triangle_json(), {{"type", "spot"}, {"spot", {{"innerConeAngle", -0.1}}}}));
  cases.push_back({"inner_cone.gltf", {"lights[0].spot.innerConeAngle: must be finite and at least 0"}});
  g = with_light(triangle_json(), {{"type", "spot"}, {"spot", json::object()}});
  g["nodes"][1]["scale"] = {1, 1, 0};
  scene("flat_spot.gltf", g);
  cases.push_back({"flat_spot.gltf", {"nodes[1]: the transform collapses the -Z axis, the spot light's direction"}});
  scene("far_range.gltf", with_light(triangle_json(), {{"type", "point"}, {"range", "far"}}));
  cases.push_back({"far_range.gltf", {"lights[0].range: must be a number"}});
  g = triangle_json();
  g["materials"] = json::array({{{"emissiveFactor", {-1, 0, 0}}}});
  g["meshes"][0]["primitives"][0]["material"] = 0;
  scene("negative_emission.gltf", g);
  cases.push_back(
      {"negative_emission.gltf", {"materials[0].emissiveFactor: must be three finite numbers from 0 to 1"}});
  g["materials"] = json::array({{{"emissiveFactor", {1, 1, 1}},
                                 {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", -5}}}}}}});
  scene("negative_strength.gltf", g);
  cases.push_back({"negative_strength.gltf",
                   {"materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength: must be finite and "
                    "non-negative"}});
  g["materials"][0]["emissiveFactor"] = {0, 2, 0};
  scene("bright_factor.gltf", g);
  cases.push_back({"bright_factor.gltf", {"materials[0].emissiveFactor: must be three finite numbers from 0 to 1"}});
  g["materials"] =
      json::array({{{"emissiveFactor", {1, 1, 1}},
                    {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 1e300}}}}}}});
  scene("hot_emission.gltf", g);
  cases.push_back(
      {"hot_emission.gltf", {"materials[0]: emissiveFactor x emissiveStrength overflows single precision"}});

  // Animations: checked whether or not a time is asked for. Times 0, 1, 0.5 s; rotations 1, 2 (not unit) and 1.
  std::string animation_bin = triangle_bin();
  for (float t : {0.0f, 1.0f, 0.5f}) append(animation_bin, t);
  for (float w : {1.0f, 2.0f, 1.0f}) {
    for (float q : {0.0f, 0.0f, 0.0f, w}) append(animation_bin, q);
  }
  write(scene_dir / "animation.bin", animation_bin);
  auto animated = [](std::uint64_t keyframes, int node) {
    json a = triangle_json("animation.bin");
    a["buffers"][0]["byteLength"] = 44 + 12 + 48;
    a["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 44}, {"byteLength", 12}});
    a["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 56}, {"byteLength", 48}});
    a["accessors"].push_back({{"bufferView", 2}, {"componentType", 5126}, {"count", keyframes}, {"type", "SCALAR"}});
    a["accessors"].push_back({{"bufferView", 3}, {"componentType", 5126}, {"count", keyframes}, {"type", "VEC4"}});
    a["animations"] =
        json::array({{{"channels", {{{"sampler", 0}, {"target", {{"node", node}, {"path", "rotation"}}}}}},
                      {"samplers", {{{"input", 2}, {"output", 3}}}}}});
    return a;
  };
  scene("backwards_time.gltf", animated(3, 0));
  cases.push_back({"backwards_time.gltf",
                   {"animations[0].samplers[0].input: accessors[2] element 2 (0.5) is not greater than element 1 (1); "
                    "keyframe times must increase strictly"}});
  scene("long_quaternion.gltf", animated(2, 0));
  cases.push_back({"long_quaternion.gltf",
                   {"animations[0].channels[0]: keyframe 1 of nodes[0].rotation (accessors[3] element 1) is not a "
                    "unit quaternion (length 2)"}});
  scene("missing_target.gltf", animated(2, 5));
  cases.push_back({"missing_target.gltf", {"animations[0].channels[0].target.node: node 5 does not exist (1 nodes)"}});

  // Geometry that is not there.
  write(scene_dir / "degenerate.bin", triangle_bin({0, 0, 0, 1, 1, 1, 2, 2, 2}));
  scene("degenerate.gltf", triangle_json("degenerate.bin"));
  cases.push_back({"degenerate.gltf", {"all 1 triangles have zero area (degenerate mesh)"}});
  write(scene_dir / "point.bin", triangle_bin({1, 2, 3, 1, 2, 3, 1, 2, 3}));
  scene("point.gltf", triangle_json("point.bin"));
  cases.push_back({"point.gltf", {"all 1 triangles have zero area"}});
  scene("empty.gltf", json{{"asset", {{"version", "2.0"}}}});
  cases.push_back({"empty.gltf", {"the scene has no triangles to voxelize"}});
  g = triangle_json();
  g["meshes"][0]["primitives"][0]["mode"] = 0;
  scene("points_only.gltf", g);
  cases.push_back(
      {"points_only.gltf", {"mode 0 (POINTS) is not a triangle list; skipped", "no triangles to voxelize"}});
  g = triangle_json();
  g["asset"]["version"] = "1.0";
  scene("version1.gltf", g);
  cases.push_back({"version1.gltf", {"asset.version"}});
  return cases;
}

/// Whether `irvol render` works here at all (EGL surfaceless with Mesa); the hostile files are tried against
/// it only then.
bool render_works(const fs::path& dir, std::string& why) {
  const CommandResult r = run_work("render builtin:cornell --resolution 8 --updates 1 --width 16 --height 16 --out " +
                              (dir / "probe.png").string());
  fs::remove(dir / "probe.png");
  why = r.output;
  return r.exit_code == 0;
}

TEST(HostileInput, EveryHostileFileIsRefusedByNameLeavingOutputIntact) {
  TempDir root("files");
  const std::vector<HostileCase> cases = write_hostile_scenes(root.path());
  const fs::path out = root.path() / "out";
  fs::create_directories(out);
  std::ofstream(out / "light.npy") << "previous light";
  std::ofstream(out / "grid.json") << "previous grid";
  std::ofstream(out / "slices.png") << "previous slices";
  std::ofstream(out / "image.png") << "previous image";
  const auto before = snapshot(out);
  std::string why;
  const bool render = render_works(root.path(), why);
  if (!render)
    std::cout << "[ NOTE ] irvol render does not work here, hostile files tried with simulate only:\n" << why;
  for (const HostileCase& c : cases) {
    const std::string file = (root.path() / "scenes" / c.file).string();
    std::vector<std::string> expected = c.expected;
    expected.push_back(file + ": ");
    const CommandResult simulate = run("simulate " + file + " --resolution 16 --updates 5 --out " + out.string() +
                                       " --png " + (out / "slices.png").string());
    expect_refusal(simulate, "simulate " + c.file, expected);
    if (render) {
      const CommandResult rendered =
          run("render " + file + " --resolution 16 --updates 5 --width 32 --height 32 --out " +
              (out / "image.png").string());
      expect_refusal(rendered, "render " + c.file, expected);
    }
    EXPECT_EQ(snapshot(out), before) << c.file << ": a refused run must leave earlier output (and no temporary) behind";
  }
}

TEST(HostileInput, ImpossibleRequestsAreRefusedBeforeAnyWork) {
  TempDir root("requests");
  const fs::path out = root.path() / "out";
  fs::create_directories(out);
  std::ofstream(out / "light.npy") << "previous light";
  std::ofstream(root.path() / "plainfile") << "x";
  const auto before = snapshot(out);
  const std::string to = " --out " + out.string();
  struct Request {
    std::string arguments;
    std::vector<std::string> expected;
    bool needs_device = false;
  };
  const std::vector<Request> requests = {
      {"--grid 4096,4096,4096" + to,
       {"a 4096x4096x4096 grid with float storage", "needs", "MiB but the device", "allows at most"},
       true},
      {"--resolution 16384" + to, {"grid with float storage", "needs one buffer of", "MiB but the device"}, true},
      {"--grid 2048,2048,1024 --storage half" + to, {"grid with half storage", "needs"}, true},
      {"--resolution 0" + to, {"--resolution 0: expected 3 to 16384 cells"}},
      {"--resolution -5" + to, {"--resolution -5: expected 3 to 16384 cells"}},
      {"--resolution 99999999999" + to, {"--resolution", "99999999999"}},
      {"--grid 0,5,5" + to, {"--grid '0,5,5': each size must be a whole number from 3 to 16384"}},
      {"--grid -4,5,5" + to, {"--grid '-4,5,5': each size must be a whole number from 3 to 16384"}},
      {"--grid 5,5,16385" + to, {"--grid '5,5,16385'"}},
      {"--grid 5,5,x" + to, {"--grid '5,5,x': 'x' is not a finite number"}},
      {"--preservation 0" + to, {"preservation 0", "expected a value in (0, 1]"}},
      {"--preservation 1.5" + to, {"preservation 1.5", "expected a value in (0, 1]"}},
      {"--preservation -0.5" + to, {"preservation -0.5", "expected a value in (0, 1]"}},
      {"--preservation nan" + to, {"preservation nan", "expected a value in (0, 1]"}},
      {"--preservation inf" + to, {"preservation inf", "expected a value in (0, 1]"}},
      {"--kernel sharpen" + to, {"unknown kernel 'sharpen': expected blur, contribution, final or directional"}},
      {"--neighbours 8" + to, {"neighbours 8: expected 6, 18 or 26"}},
      {"--updates 99999999999" + to, {"--updates", "99999999999"}},
      {"--light 0,0,0,1e39,1,1" + to, {"--light '0,0,0,1e39,1,1': value out of float range"}},
      {"--light 0,0,0,nan,1,1" + to, {"--light '0,0,0,nan,1,1': 'nan' is not a finite number"}},
      {"--light 0,0,0,1,1" + to, {"--light '0,0,0,1,1': expected x,y,z,r,g,b"}},
      {"--light spot:0,0,0,0,0,0,1,1,1,10,20" + to,
       {"--light 'spot:0,0,0,0,0,0,1,1,1,10,20': the direction must not be zero"}},
      {"--light spot:0,0,0,0,-1,0,1,1,1,30,20" + to,
       {"--light 'spot:0,0,0,0,-1,0,1,1,1,30,20': cone angles must satisfy 0 <= inner < outer <= 90"}},
      {"--light directional:0,-1,0,1,1,-1" + to, {"colour must not be negative"}},
      {"--light cone:0,0,0,1,1,1" + to, {"--light 'cone:0,0,0,1,1,1': unknown light type 'cone'"}},
      {"--light 0,0,0,1,1,1,range=-1" + to, {"range=-1 must be positive"}},
      {"--converge -1e-3" + to, {"--converge"}},
      {"--converge -1" + to, {"--converge -1: expected a positive tolerance"}},
      {"--no-such-option" + to, {"--no-such-option"}},
      {"--out " + (root.path() / "plainfile" / "sub").string(), {(root.path() / "plainfile").string()}},
      {"--out /proc/irvol-robustness-out", {"/proc/irvol-robustness-out"}},
      {"--png " + (root.path() / "plainfile" / "x.png").string(), {(root.path() / "plainfile").string()}},
  };
  const bool have_device = !test::all_devices().empty();
  for (const Request& q : requests) {
    if (q.needs_device && !have_device) continue;
    expect_refusal(run("simulate " + q.arguments), "simulate " + q.arguments, q.expected);
  }
  // The same requests through render fail the same way (its own options are render_test's).
  std::string why;
  if (render_works(root.path(), why)) {
    for (const Request& q : {requests[0], requests[3], requests[10], requests[15]}) {
      if (q.needs_device && !have_device) continue;
      const std::string arguments =
          q.arguments.substr(0, q.arguments.find(" --out")) + " --out " + (out / "image.png").string();
      expect_refusal(run("render " + arguments), "render " + arguments, q.expected);
    }
  }
  EXPECT_EQ(snapshot(out), before) << "a refused run must leave earlier output untouched";
  EXPECT_FALSE(fs::exists(root.path() / "plainfile" / "sub"));
}

TEST(HostileInput, MissingOpenClPlatformIsNamed) {
  // ocl-icd looks for ICDs only in OCL_ICD_VENDORS when it is set: an empty folder is a machine without one.
  TempDir root("noicd");
  const fs::path out = root.path() / "out";
  fs::create_directories(out);
  std::ofstream(out / "light.npy") << "previous light";
  const std::string env = "OCL_ICD_VENDORS=" + root.path().string() + " OCL_ICD_FILENAMES=";
  const std::vector<std::string> expected = {"no OpenCL platform is installed", "clGetPlatformIDs",
                                             "install an ICD such as pocl-opencl-icd"};
  expect_refusal(run("simulate --resolution 8 --updates 1 --out " + out.string(), env), "simulate without ICD",
                 expected);
  expect_refusal(run("devices", env), "devices without ICD", expected);
  EXPECT_EQ(read_file(out / "light.npy"), "previous light");
}

TEST(HostileInput, KernelBuildFailureShowsTheLogAndLeavesOutputIntact) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  TempDir root("kernels");
  const fs::path kernels = root.path() / "kernels";
  fs::create_directories(kernels);
  for (const auto& entry : fs::directory_iterator(fs::path(IRVOL_SOURCE_DIR) / "kernels")) {
    fs::copy_file(entry.path(), kernels / entry.path().filename());
  }
  std::ofstream(kernels / "voxelize.cl", std::ios::app) << "\n__kernel void broken(global int* x) { x[0] = y; }\n";
  const fs::path out = root.path() / "out";
  fs::create_directories(out);
  std::ofstream(out / "light.npy") << "previous light";
  const CommandResult r =
      run("simulate --resolution 8 --updates 1 --out " + out.string(), "IRVOL_KERNEL_DIR=" + kernels.string());
  expect_refusal(r, "simulate with a broken voxelize.cl", {"clBuildProgram", "voxelize.cl", "build log", "'y'"});
  EXPECT_EQ(read_file(out / "light.npy"), "previous light");
  EXPECT_FALSE(fs::exists(out / "grid.json"));
}

// ---------------------------------------------------------------------------------------------------------------
// Scale

Scene scaled(Scene scene, float s) {
  for (glm::vec3& p : scene.positions) p *= s;
  for (Light& l : scene.lights) l.position *= s;
  return scene;
}

TEST(Scale, TheSameSceneAtOneMillionthAndAMillionUnitsVoxelizesAndLightsTheSame) {
  // The Cornell box is in millimetres (556 across): scaled by 1e-9 and 1e3 it spans 5.6e-7 and 5.6e5 units,
  // scaled by 1e-6 and 1e6 it spans 5.6e-4 and 5.6e8.
  const Scene unit = builtin_scene("cornell");
  const GridSpec unit_grid = fit_grid(unit.bounds(), 27);
  const std::vector<std::uint8_t> unit_solid = voxelize_reference(unit, unit_grid);
  SimulationParams params;
  ReferenceSimulation unit_sim(unit_grid, unit_solid, params);
  unit_sim.set_lights(unit.lights);
  unit_sim.reset();
  unit_sim.step(80);
  const std::vector<float> unit_light = unit_sim.light_flat();
  for (float s : {1e-9f, 1e-6f, 1e3f, 1e6f}) {
    SCOPED_TRACE("scale " + std::to_string(s));
    const Scene scene = scaled(unit, s);
    const GridSpec grid = fit_grid(scene.bounds(), 27);
    ASSERT_EQ(grid.dims, unit_grid.dims);
    EXPECT_NEAR(grid.cell_size / s, unit_grid.cell_size, 1e-5 * unit_grid.cell_size);
    const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
    std::size_t differing = 0;
    for (std::size_t c = 0; c < solid.size(); ++c) differing += solid[c] != unit_solid[c];
    EXPECT_EQ(differing, 0u) << "cells voxelized differently from unit scale";
    for (Device& device : test::all_devices()) {
      EXPECT_EQ(voxelize_on_device(device, scene, grid), solid) << device.info().name;
    }
    ReferenceSimulation sim(grid, solid, params);
    sim.set_lights(scene.lights);
    sim.reset();
    for (std::size_t l = 0; l < scene.lights.size(); ++l) {
      EXPECT_EQ(sim.light_placements()[l].cell, unit_sim.light_placements()[l].cell);
    }
    sim.step(80);
    EXPECT_EQ(sim.light_flat(), unit_light) << "the light must not depend on the scene's units";
  }
}

TEST(Scale, CoordinatesBeyondFloatArithmeticAreRefusedByTheLoader) {
  TempDir dir("scale");
  for (const float big : {3e38f, -1e31f}) {
    dir.write("big.bin", triangle_bin({0, 0, 0, big, 0, 0, 0, 1, 0}));
    const fs::path file = dir.write("big.gltf", triangle_json("big.bin").dump());
    try {
      load_gltf(file);
      ADD_FAILURE() << big << " was accepted";
    } catch (const SceneError& e) {
      EXPECT_NE(
          std::string(e.what()).find(file.string() + ": meshes[0].primitives[0].attributes.POSITION: vertex 1 lies at"),
          std::string::npos)
          << e.what();
      EXPECT_NE(std::string(e.what()).find("beyond 1e30"), std::string::npos) << e.what();
    }
  }
  // 1e29 is still fine: a grid over it is computed in single precision without overflow.
  dir.write("big.bin", triangle_bin({0, 0, 0, 1e29f, 0, 0, 0, 1e29f, 0}));
  const Scene scene = load_gltf(dir.write("big.gltf", triangle_json("big.bin").dump()));
  const GridSpec grid = fit_grid(scene.bounds(), 16);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  EXPECT_GT(std::count(solid.begin(), solid.end(), std::uint8_t{1}), 0);
}

// ---------------------------------------------------------------------------------------------------------------
// Long runs

std::size_t resident_bytes() {
  std::ifstream statm("/proc/self/statm");
  std::size_t pages = 0, resident = 0;
  statm >> pages >> resident;
  return resident * static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
}

IRVOL_DEVICE_TEST_SUITE(LongRun);

TEST_P(LongRun, TenThousandUpdatesOfHdrLightStayFiniteAndInRangeWithoutGrowingMemory) {
  {
    Device& device = device_under_test();
    const Scene scene = builtin_scene("corridor");
    const GridSpec grid = fit_grid(scene.bounds(), 20);
    const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
    std::vector<Light> lights = scene.lights;
    lights[0].color = glm::vec3(1e6f, 1e6f, 1e6f);
    lights[1].color = glm::vec3(1e6f, 0.0f, 1e-3f);
    lights[2].color = glm::vec3(3e5f, 7e4f, 1.0f);
    for (const Storage storage : {Storage::Float, Storage::Half}) {
      for (const KernelKind kernel : {KernelKind::Contribution, KernelKind::Final}) {
        SimulationParams params;
        params.kernel = kernel;
        params.preservation = 1.0f;  // no loss: the light tends to the sources everywhere, the hardest case
        params.storage = storage;
        params.visibility = kernel == KernelKind::Final;
        SCOPED_TRACE(device.info().name + ", " + to_string(storage) + ", " + to_string(kernel));
        Simulation sim(device, grid, solid, params);
        sim.set_lights(lights);
        sim.reset();
        const float limit = storage == Storage::Half ? 65504.0f : 1e6f;
        std::size_t resident_after_first = 0;
        float largest = 0.0f;
        for (int chunk = 0; chunk < 10; ++chunk) {
          sim.step(1000);
          const std::vector<float> light = sim.download_light();
          for (float v : light) {
            ASSERT_TRUE(std::isfinite(v)) << "after " << sim.updates_run() << " updates";
            ASSERT_GE(v, 0.0f);
            ASSERT_LE(v, limit);
            largest = std::max(largest, v);
          }
          if (chunk == 0) resident_after_first = resident_bytes();
        }
        EXPECT_EQ(sim.updates_run(), 10000);
        EXPECT_EQ(largest, limit) << "the brightest cell holds the source (clamped to 65504 in half storage)";
        const std::size_t growth =
            resident_bytes() > resident_after_first ? resident_bytes() - resident_after_first : 0;
#if defined(__SANITIZE_ADDRESS__)
        // AddressSanitizer keeps freed memory in its quarantine (256 MiB by default), so resident memory grows
        // with every download here whatever irvol does; the normal build makes this check.
        std::cout << "resident memory grew by " << growth << " bytes; not checked under AddressSanitizer\n";
#else
        EXPECT_LT(growth, std::size_t{16} << 20) << "resident memory grew by " << growth << " bytes over 9,000 updates";
#endif
      }
    }
  }
}

TEST(LongRunCli, HalfStorageSaysOnceThatItClampsBrightLights) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  TempDir root("half");
  const std::string lights = " --light 0,250,0,1e6,1e6,1e6 --light 100,250,100,7e4,1,1 --light -100,250,0,10,10,10";
  const CommandResult half =
      run_work("simulate --volume diffusion --sources lights --resolution 16 --updates 10000 --preservation 1 --storage half" + lights +
          " --out " + root.path().string());
  ASSERT_EQ(half.exit_code, 0) << half.output;
  const std::string note =
      "2 light cells have a colour channel above 65504 (the brightest 1e+06), the largest "
      "half-precision value; --storage half clamps it to 65504";
  const std::size_t first = half.output.find(note);
  EXPECT_NE(first, std::string::npos) << half.output;
  EXPECT_EQ(half.output.find("65504", first + note.size()), std::string::npos) << "said more than once:\n"
                                                                               << half.output;
  const std::string light = read_file(root.path() / "light.npy");
  ASSERT_GT(light.size(), 128u);
  const std::size_t header = 10 + (static_cast<unsigned char>(light[8]) | static_cast<unsigned char>(light[9]) << 8);
  std::vector<float> values((light.size() - header) / 4);
  std::memcpy(values.data(), light.data() + header, values.size() * 4);
  EXPECT_EQ(*std::max_element(values.begin(), values.end()), 65504.0f);
  EXPECT_TRUE(std::all_of(values.begin(), values.end(), [](float v) { return std::isfinite(v); }));
  const CommandResult full = run_work("simulate --volume diffusion --resolution 16 --updates 10 --storage float" + lights);
  ASSERT_EQ(full.exit_code, 0) << full.output;
  EXPECT_EQ(full.output.find("65504"), std::string::npos) << full.output;
}

// ---------------------------------------------------------------------------------------------------------------
// Device failures, injected through the device layer

/// A device of its own (its own fault counters), the same one as `shared`.
Device reopen(const Device& shared) { return Device::open({shared.info().platform_index, shared.info().device_index}); }

/// Makes the device's call at `point` fail with `code` after `calls_before` successful ones (as
/// DeviceOptions::fault does from the start), or with Point::None never.
void arm_fault(Device& device, FaultInjection::Point point, int calls_before, cl_int code) {
  device.impl().inject_fault(FaultInjection{point, calls_before, code});
}

template <class F>
std::string device_error_of(F&& f) {
  try {
    f();
  } catch (const DeviceError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("not a DeviceError: ") + e.what();
  }
  return "no error";
}

IRVOL_DEVICE_TEST_SUITE(DeviceFailure);

TEST_P(DeviceFailure, EveryInjectedFailureEndsInADeviceErrorNamingTheCall) {
  {
    Device& shared = device_under_test();
    Device device = reopen(shared);
    const Scene scene = builtin_scene("corridor");
    const GridSpec grid = fit_grid(scene.bounds(), 16);
    const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
    SimulationParams params;
    params.visibility = true;
    ReferenceSimulation reference(grid, solid, params);
    reference.set_lights(scene.lights);
    reference.reset();
    reference.step(20);
    const std::string alloc = "clCreateBuffer: CL_MEM_OBJECT_ALLOCATION_FAILURE";
    const std::string launch = "clEnqueueNDRangeKernel: CL_OUT_OF_RESOURCES";
    // Fail each allocation of a whole run in turn, until a run makes no more.
    int failed = 0;
    for (int before = 0; before < 64; ++before) {
      SCOPED_TRACE("allocation " + std::to_string(before));
      arm_fault(device, FaultInjection::Point::Allocation, before, CL_MEM_OBJECT_ALLOCATION_FAILURE);
      const std::string message = device_error_of([&] {
        Simulation sim(device, grid, solid, params);
        sim.set_lights(scene.lights);
        sim.reset();
        sim.step(20);
        sim.run_until_converged(1e-3f, 5);
        sim.download_visibility();
      });
      arm_fault(device, FaultInjection::Point::None, 0, CL_SUCCESS);
      if (message == "no error") break;
      ++failed;
      EXPECT_NE(message.find(alloc), std::string::npos) << message;
    }
    EXPECT_GE(failed, 3) << "a simulation with visibility allocates at least two light buffers and the flags";
    for (const auto& [before, code, expected] : std::vector<std::tuple<int, cl_int, std::string>>{
             {0, CL_OUT_OF_RESOURCES, launch + " (resetting the simulation)"},
             {5, CL_OUT_OF_RESOURCES, launch + " (running an update)"},
             {7, CL_OUT_OF_HOST_MEMORY, "CL_OUT_OF_HOST_MEMORY"},
             {9, CL_INVALID_WORK_GROUP_SIZE, "CL_INVALID_WORK_GROUP_SIZE"}}) {
      SCOPED_TRACE("enqueue " + std::to_string(before));
      Simulation sim(device, grid, solid, params);
      sim.set_lights(scene.lights);
      arm_fault(device, FaultInjection::Point::Enqueue, before, code);
      const std::string message = device_error_of([&] {
        sim.reset();
        sim.step(20);
      });
      EXPECT_NE(message.find(expected), std::string::npos) << message;
      // The simulation is still usable once the device works again: a reset and the same updates give the
      // reference's light.
      sim.reset();
      sim.step(20);
      EXPECT_EQ(sim.download_light(), reference.light_flat());
    }
    {
      Simulation sim(device, grid, solid, params);
      sim.set_lights(scene.lights);
      sim.reset();
      arm_fault(device, FaultInjection::Point::Enqueue, 1, CL_OUT_OF_RESOURCES);
      const std::string converge = device_error_of([&] { sim.run_until_converged(1e-6f, 100); });
      EXPECT_NE(converge.find(launch), std::string::npos) << converge;
      arm_fault(device, FaultInjection::Point::Enqueue, 0, CL_OUT_OF_RESOURCES);
      const std::string lookup = device_error_of([&] { sim.lookup({glm::vec3(0.0f)}, {}, LookupOptions{}); });
      EXPECT_NE(lookup.find(launch), std::string::npos) << lookup;
      arm_fault(device, FaultInjection::Point::Allocation, 0, CL_MEM_OBJECT_ALLOCATION_FAILURE);
      const std::string lookup_alloc = device_error_of([&] { sim.lookup({glm::vec3(0.0f)}, {}, LookupOptions{}); });
      EXPECT_NE(lookup_alloc.find(alloc), std::string::npos) << lookup_alloc;
    }
    for (const FaultInjection::Point point : {FaultInjection::Point::Allocation, FaultInjection::Point::Enqueue}) {
      const bool allocation = point == FaultInjection::Point::Allocation;
      arm_fault(device, point, 0, allocation ? CL_MEM_OBJECT_ALLOCATION_FAILURE : CL_OUT_OF_RESOURCES);
      const std::string message = device_error_of([&] { voxelize_on_device(device, scene, grid); });
      EXPECT_NE(message.find(allocation ? alloc : launch), std::string::npos) << message;
    }
    EXPECT_EQ(voxelize_on_device(device, scene, grid), solid) << "the device works again after the failures";
  }
}

}  // namespace
}  // namespace irvol
