// The irvol command line, run as a user would: outputs a NumPy reader loads, results equal to the C++
// reference, and clear refusals (non-zero exit, a message naming the value) for bad requests.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <utility>

#include <nlohmann/json.hpp>

#include "animated_scene.hpp"
#include "irvol/reference.hpp"
#include "irvol/voxelize.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

namespace fs = std::filesystem;

using test::CommandResult;

/// Runs irvol with `arguments`, with `environment` (e.g. "IRVOL_DEVICE=0.0") added to its environment.
CommandResult run(const std::string& arguments, const std::string& environment = "") {
  return test::run_command("env " + environment + " " + std::string(IRVOL_EXE) + " " + arguments);
}

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("irvol-cli-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  return dir;
}

/// Minimal .npy reader for float32 files (enough to check what irvol writes).
std::vector<float> read_npy_float(const fs::path& path, std::string& header) {
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.size() < 10) return {};
  const std::size_t length = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
  header = bytes.substr(10, length);
  std::vector<float> data((bytes.size() - 10 - length) / 4);
  std::memcpy(data.data(), bytes.data() + 10 + length, data.size() * 4);
  return data;
}

bool have_numpy() { return std::system("/usr/bin/python3 -c 'import numpy' >/dev/null 2>&1") == 0; }

TEST(Cli, DevicesListsEachDeviceWithItsCapabilities) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const CommandResult r = run("devices");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("device 0.0"), std::string::npos) << r.output;
  // The device a command opens without --platform/--device is marked, once.
  const std::size_t mark = std::min(r.output.find("(the default)"), r.output.find("(IRVOL_DEVICE's choice)"));
  ASSERT_NE(mark, std::string::npos) << r.output;
  EXPECT_EQ(r.output.find(" (the default)", mark + 1), std::string::npos) << r.output;
  for (const char* word : {"compute units", "global memory", "max allocation", "OpenCL C", "cl_khr_gl_sharing",
                           "cl_khr_fp16", "3D image writes"}) {
    EXPECT_NE(r.output.find(word), std::string::npos) << word;
  }
}

TEST(Cli, SimulateBothBuiltinScenesWritesFilesNumpyLoads) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_numpy()) GTEST_SKIP() << "/usr/bin/python3 with numpy is not installed (scripts/setup.sh installs it)";
  for (const std::string scene : {"cornell", "corridor"}) {
    const fs::path dir = fresh_dir(scene);
    const CommandResult r =
        run("simulate builtin:" + scene + " --volume diffusion --sources lights --resolution 24 --updates 40 --out " +
            dir.string() + " --png " + (dir / "slices.png").string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find("cell updates/s"), std::string::npos) << r.output;
    const std::string check = "/usr/bin/python3 -c \"import json, numpy; d='" + dir.string() +
                              "'; g=json.load(open(d+'/grid.json')); nx,ny,nz=g['dims']; L=numpy.load(d+'/light.npy'); "
                              "S=numpy.load(d+'/solid.npy'); "
                              "assert L.dtype==numpy.float32 and L.shape==(nz,ny,nx,3), L.shape; "
                              "assert S.dtype==numpy.uint8 and S.shape==(nz,ny,nx); assert S.sum()==g['solidCells']; "
                              "assert len(g['gridToWorld'])==4 and all(len(r)==4 for r in g['gridToWorld']); "
                              "assert g['updates']==40 and g['kernel']=='final'; "
                              "lit=[l for l in g['lights'] if l['injected']]; assert lit; i,j,k=lit[0]['cell']; "
                              "assert L[k,j,i].max()>0 and numpy.isfinite(L).all(); "
                              "assert g['timings']['cellUpdatesPerSecond']>0\"";
    EXPECT_EQ(std::system(check.c_str()), 0) << "numpy could not load or check the output in " << dir;
    std::ifstream png(dir / "slices.png", std::ios::binary);
    char signature[8] = {};
    png.read(signature, 8);
    EXPECT_EQ(std::string(signature, 8), "\x89PNG\r\n\x1a\n");
    fs::remove_all(dir);
  }
}

// --kernel directional: directional.npy holds 12 coefficients per cell, light.npy their c0, grid.json names the
// basis and the bounces; the surfaces' light is in it (some open cell lit, no negative c0), and the solid cells hold
// surface records (unit normals or none, light that is not negative, some of it lit).
std::string file_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

/// Writes DIR/NAME.gltf and its buffer: a floor slab and a unit block (one cube mesh, two nodes) with a point
/// light above them. With `animated`, the block's node is moved by a LINEAR translation from (-1.5, 0.5, 0) at 0 s
/// to (1.5, 0.5, 0) at 2 s; otherwise it stands at `block_x`.
fs::path write_block_scene(const fs::path& dir, const std::string& name, bool animated, float block_x) {
  const float cube[8][3] = {{-0.5f, -0.5f, -0.5f}, {0.5f, -0.5f, -0.5f}, {0.5f, 0.5f, -0.5f}, {-0.5f, 0.5f, -0.5f},
                            {-0.5f, -0.5f, 0.5f},  {0.5f, -0.5f, 0.5f},  {0.5f, 0.5f, 0.5f},  {-0.5f, 0.5f, 0.5f}};
  const std::uint16_t faces[36] = {0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
                                   3, 6, 2, 3, 7, 6, 0, 4, 7, 0, 7, 3, 1, 2, 6, 1, 6, 5};
  const float times[2] = {0.0f, 2.0f};
  const float moves[2][3] = {{-1.5f, 0.5f, 0.0f}, {1.5f, 0.5f, 0.0f}};
  std::string bytes(reinterpret_cast<const char*>(cube), sizeof(cube));
  bytes.append(reinterpret_cast<const char*>(faces), sizeof(faces));
  bytes.append(reinterpret_cast<const char*>(times), sizeof(times));
  bytes.append(reinterpret_cast<const char*>(moves), sizeof(moves));
  std::ofstream(dir / (name + ".bin"), std::ios::binary) << bytes;
  nlohmann::json block = {{"mesh", 0}, {"translation", {animated ? -1.5f : block_x, 0.5f, 0.0f}}};
  nlohmann::json gltf = {
      {"asset", {{"version", "2.0"}}},
      {"extensionsUsed", {"KHR_lights_punctual"}},
      {"extensions", {{"KHR_lights_punctual", {{"lights", {{{"type", "point"}, {"intensity", 40.0}}}}}}}},
      {"scene", 0},
      {"scenes", {{{"nodes", {0, 1, 2}}}}},
      {"nodes",
       {{{"mesh", 0}, {"scale", {6.0, 0.2, 4.0}}, {"translation", {0.0, -0.1, 0.0}}},
        block,
        {{"translation", {0.0, 3.0, 0.0}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}}}},
      {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}}}}}},
      {"buffers", {{{"uri", name + ".bin"}, {"byteLength", bytes.size()}}}},
      {"bufferViews",
       {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 96}},
        {{"buffer", 0}, {"byteOffset", 96}, {"byteLength", 72}},
        {{"buffer", 0}, {"byteOffset", 168}, {"byteLength", 8}},
        {{"buffer", 0}, {"byteOffset", 176}, {"byteLength", 24}}}},
      {"accessors",
       {{{"bufferView", 0},
         {"componentType", 5126},
         {"count", 8},
         {"type", "VEC3"},
         {"min", {-0.5, -0.5, -0.5}},
         {"max", {0.5, 0.5, 0.5}}},
        {{"bufferView", 1}, {"componentType", 5123}, {"count", 36}, {"type", "SCALAR"}},
        {{"bufferView", 2}, {"componentType", 5126}, {"count", 2}, {"type", "SCALAR"}, {"min", {0.0}}, {"max", {2.0}}},
        {{"bufferView", 3}, {"componentType", 5126}, {"count", 2}, {"type", "VEC3"}}}}};
  if (animated) {
    nlohmann::json sampler = {{"input", 2}, {"output", 3}, {"interpolation", "LINEAR"}};
    nlohmann::json channel = {{"sampler", 0}, {"target", {{"node", 1}, {"path", "translation"}}}};
    nlohmann::json slide = {{"name", "slide"}};
    slide["samplers"] = nlohmann::json::array({sampler});
    slide["channels"] = nlohmann::json::array({channel});
    gltf["animations"] = nlohmann::json::array({slide});
  }
  const fs::path file = dir / (name + ".gltf");
  std::ofstream(file) << gltf.dump(1);
  return file;
}

// --time poses a file's animations before voxelizing: the block slid half way equals the same file with the block
// placed there by hand, array for array; without --time the rest pose, said in a note; a time on a scene without
// animations is said to pose nothing; a time that is not a number is refused.
TEST(Cli, TimePosesTheAnimationBeforeVoxelizing) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const fs::path dir = fresh_dir("time");
  fs::create_directories(dir);
  const fs::path animated = write_block_scene(dir, "animated", true, 0.0f);
  const fs::path placed = write_block_scene(dir, "placed", false, 0.0f);
  const fs::path rest = write_block_scene(dir, "rest", false, -1.5f);
  const auto simulate = [&](const std::string& arguments, const std::string& out) {
    const CommandResult r = run("simulate " + arguments + " --resolution 20 --out " + (dir / out).string());
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return r.output;
  };
  const std::string posed_output = simulate(animated.string() + " --time 1", "posed");
  EXPECT_EQ(posed_output.find("rest pose"), std::string::npos) << posed_output;
  simulate(placed.string(), "placed");
  const std::string rest_output = simulate(animated.string(), "animated-rest");
  EXPECT_NE(rest_output.find("has 1 animation (0 to 2 s), left in the rest pose"), std::string::npos) << rest_output;
  simulate(rest.string(), "rest");
  for (const char* array : {"solid.npy", "light.npy", "directional.npy"}) {
    EXPECT_EQ(file_bytes(dir / "posed" / array), file_bytes(dir / "placed" / array)) << array;
    EXPECT_EQ(file_bytes(dir / "animated-rest" / array), file_bytes(dir / "rest" / array)) << array;
  }
  EXPECT_NE(file_bytes(dir / "posed" / "solid.npy"), file_bytes(dir / "rest" / "solid.npy"))
      << "the block must have moved";
  // Past the end the last keyframe holds.
  simulate(animated.string() + " --time 30", "clamped");
  const fs::path end = write_block_scene(dir, "end", false, 1.5f);
  simulate(end.string(), "end");
  EXPECT_EQ(file_bytes(dir / "clamped" / "solid.npy"), file_bytes(dir / "end" / "solid.npy"));

  const CommandResult builtin = run("simulate builtin:cornell --resolution 12 --time 3");
  EXPECT_EQ(builtin.exit_code, 0) << builtin.output;
  EXPECT_NE(builtin.output.find("has no animation: --time poses nothing"), std::string::npos) << builtin.output;
  const CommandResult bad = run("simulate builtin:cornell --time soon");
  EXPECT_EQ(bad.exit_code, 1) << bad.output;
  EXPECT_NE(bad.output.find("--time"), std::string::npos) << bad.output;
  fs::remove_all(dir);
}

/// The float32 values of a .npy file irvol wrote (format 1.0: a 10-byte preamble, the header, then the data).
std::vector<float> npy_floats(const fs::path& path) {
  const std::string bytes = file_bytes(path);
  if (bytes.size() < 10) return {};
  const std::size_t header = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
  const std::size_t start = 10 + header;
  std::vector<float> out((bytes.size() - std::min(bytes.size(), start)) / sizeof(float));
  if (!out.empty()) std::memcpy(out.data(), bytes.data() + start, out.size() * sizeof(float));
  return out;
}

// --frames plays the animation frame by frame, moving the volume incrementally, then settles: the result equals
// --time at the last frame's time (the same grid; solid.npy identical, directional.npy within 1e-3 of its
// largest value), and frames.json tells each frame's time, changes and seconds. render --frames writes a numbered
// image per frame. What playback cannot take is refused before any work.
TEST(Cli, FramesPlayTheAnimationIncrementallyAndEndWhereTimeDoes) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const fs::path dir = fresh_dir("frames");
  fs::create_directories(dir);
  const fs::path scene = test::write_carried_block_scene(dir);
  const std::string common = scene.string() + " --resolution 32 --rays 32 --probe-rays 32 --converge 1e-5";
  const CommandResult played = run("simulate " + common + " --frames 13 --fps 6 --out " + (dir / "A").string());
  ASSERT_EQ(played.exit_code, 0) << played.output;
  EXPECT_NE(played.output.find("after 13 frames played"), std::string::npos) << played.output;
  const CommandResult timed = run("simulate " + common + " --time 2 --out " + (dir / "B").string());
  ASSERT_EQ(timed.exit_code, 0) << timed.output;
  EXPECT_EQ(file_bytes(dir / "A" / "solid.npy"), file_bytes(dir / "B" / "solid.npy"));
  const std::vector<float> a = npy_floats(dir / "A" / "directional.npy");
  const std::vector<float> b = npy_floats(dir / "B" / "directional.npy");
  ASSERT_EQ(a.size(), b.size());
  ASSERT_FALSE(b.empty());
  float largest = 0.0f, difference = 0.0f;
  for (std::size_t i = 0; i < a.size(); ++i) {
    largest = std::max(largest, std::fabs(b[i]));
    difference = std::max(difference, std::fabs(a[i] - b[i]));
  }
  EXPECT_GT(largest, 0.0f);
  EXPECT_LE(difference, 1e-3f * largest);

  std::ifstream frames_file(dir / "A" / "frames.json");
  const nlohmann::json frames = nlohmann::json::parse(frames_file);
  EXPECT_EQ(frames.at("format"), "irvol-frames-1");
  ASSERT_EQ(frames.at("frames").size(), 13u);
  EXPECT_DOUBLE_EQ(frames["frames"][12]["time"].get<double>(), 2.0);
  EXPECT_EQ(frames["frames"][0]["trianglesMoved"], 0);
  for (int k = 1; k < 13; ++k) {
    const nlohmann::json& f = frames["frames"][static_cast<std::size_t>(k)];
    EXPECT_EQ(f["trianglesMoved"], 12) << "frame " << k;
    EXPECT_GT(f["raysRetraced"].get<std::size_t>(), 0u) << "frame " << k;
    EXPECT_LT(f["raysRetraced"].get<std::size_t>(), f["rays"].get<std::size_t>() / 2) << "frame " << k;
    EXPECT_GE(f["seconds"]["update"].get<double>(), f["seconds"]["rays"].get<double>()) << "frame " << k;
  }

  const CommandResult rendered =
      run("render " + scene.string() + " --resolution 24 --frames 3 --fps 1 --width 64 --height 48 --out " +
          (dir / "pictures" / "carried.png").string());
  ASSERT_EQ(rendered.exit_code, 0) << rendered.output;
  for (const char* name : {"carried-0000.png", "carried-0001.png", "carried-0002.png", "carried.png"}) {
    EXPECT_TRUE(fs::exists(dir / "pictures" / name)) << name;
  }
  EXPECT_NE(file_bytes(dir / "pictures" / "carried-0000.png"), file_bytes(dir / "pictures" / "carried-0002.png"))
      << "the block must have moved between the first and the last frame";

  for (const auto& [arguments, expected] : std::vector<std::pair<std::string, std::string>>{
           {"simulate builtin:cornell --fps 10", "--fps needs --frames"},
           {"simulate builtin:cornell --frames 3 --updates-per-frame 4", "--updates-per-frame is for the diffusion"},
           {"simulate builtin:cornell --frames 0", "--frames 0"},
           {"simulate builtin:cornell --frames 2 --fps 0", "--fps 0"}}) {
    const CommandResult r = run(arguments);
    EXPECT_EQ(r.exit_code, 1) << arguments << ": " << r.output;
    EXPECT_NE(r.output.find(expected), std::string::npos) << arguments << ": " << r.output;
  }
  fs::remove_all(dir);
}

TEST(Cli, SimulateDirectionalWritesItsCoefficientsAndBasis) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_numpy()) GTEST_SKIP() << "/usr/bin/python3 with numpy is not installed (scripts/setup.sh installs it)";
  for (const std::string storage : {"float", "half"}) {
    const fs::path dir = fresh_dir("directional-" + storage);
    const CommandResult r =
        run("simulate builtin:cornell --kernel directional --resolution 20 --rays 32 --probe-rays 24 "
            "--storage " +
            storage + " --out " + dir.string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find("directional: 32 rays per surface cell"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("settled"), std::string::npos) << r.output;
    const std::string check =
        "/usr/bin/python3 -c \"import json, numpy; d='" + dir.string() +
        "'; g=json.load(open(d+'/grid.json')); nx,ny,nz=g['dims']; D=numpy.load(d+'/directional.npy'); "
        "L=numpy.load(d+'/light.npy'); S=numpy.load(d+'/solid.npy'); "
        "assert D.dtype==numpy.float32 and D.shape==(nz,ny,nx,3,4), D.shape; "
        "O=S==0; assert (D[...,0][O]==L[O]).all(); assert (L[S==1]==0).all(); assert L.min()>=0 and L.max()>0; "
        "R=D.reshape(nz,ny,nx,12)[S==1]; n0=numpy.linalg.norm(R[:,6:9],axis=1); "
        "n1=numpy.linalg.norm(R[:,9:12],axis=1); "
        "assert ((abs(n0-1)<1e-2)|(n0==0)).all() and ((abs(n1-1)<1e-2)|(n1==0)).all() and (n0>0).sum()>100; "
        "assert (R[:,0:6]>=0).all() and (R[n0==0][:,0:3]==0).all() and (R[n0>0][:,0:3].sum(axis=1)>0).any(); "
        "assert numpy.isfinite(D).all(); "
        "assert g['kernel']=='directional' and g['storage']=='" +
        storage +
        "'; "
        "x=g['directional']; assert 'max(0, c0 + c1 . n)' in x['basis']; "
        "assert x['surfaceRays']==32 and x['probeRays']==24 and x['bounces']==g['updates']>0\"";
    EXPECT_EQ(std::system(check.c_str()), 0) << "numpy could not load or check the output in " << dir;
    fs::remove_all(dir);
  }
  // The lights model: the field of the lights' direct light, no bounces.
  const fs::path dir = fresh_dir("directional-lights");
  const CommandResult r =
      run("simulate builtin:corridor --kernel directional --sources lights --resolution 20 --out " + dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("direct light of 3 lights"), std::string::npos) << r.output;
  fs::remove_all(dir);
}

TEST(Cli, SimulateWithVisibilityWritesVisibilityAndNearest) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_numpy()) GTEST_SKIP() << "/usr/bin/python3 with numpy is not installed (scripts/setup.sh installs it)";
  const fs::path dir = fresh_dir("visibility");
  const CommandResult r =
      run("simulate builtin:corridor --volume diffusion --sources lights --resolution 24 --updates 60 --visibility "
          "--visibility-threshold "
          "0.7 --out " +
          dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string check =
      "/usr/bin/python3 -c \"import json, numpy; d='" + dir.string() +
      "'; g=json.load(open(d+'/grid.json')); nx,ny,nz=g['dims']; V=numpy.load(d+'/visibility.npy'); "
      "N=numpy.load(d+'/nearest.npy'); S=numpy.load(d+'/solid.npy'); "
      "assert V.dtype==numpy.float32 and V.shape==(nz,ny,nx); assert N.dtype==numpy.int32 and N.shape==(nz,ny,nx); "
      "assert g['visibility'] is True and abs(g['visibilityThreshold']-0.7)<1e-6; "
      "assert (V[S==1]==0).all() and V.min()>=0 and V.max()<=1+1e-6 and (V<0.5).any(); "
      "assert N.min()>=-1 and N.max()<len(g['lights']) and (N>=0).any(); "
      "i,j,k=g['lights'][0]['cell']; assert N[k,j,i]==0 and V[k,j,i]==1\"";
  EXPECT_EQ(std::system(check.c_str()), 0) << "numpy could not load or check the output in " << dir;
  fs::remove_all(dir);
}

TEST(Cli, SimulateEqualsTheReferenceForEachKernel) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const Scene scene = builtin_scene("corridor");
  const GridSpec grid = fit_grid(scene.bounds(), 20);
  const auto solid = voxelize_reference(scene, grid);
  struct Case {
    std::string options;
    SimulationParams params;
  };
  std::vector<Case> cases;
  for (const auto& [name, kind] :
       {std::pair{"blur", KernelKind::Blur}, std::pair{"contribution", KernelKind::Contribution},
        std::pair{"final", KernelKind::Final}}) {
    SimulationParams p;
    p.kernel = kind;
    p.neighbours = kind == KernelKind::Blur ? 6 : 18;
    p.preservation = kind == KernelKind::Blur ? 1.0f : 0.95f;
    p.storage = kind == KernelKind::Final ? Storage::Half : Storage::Float;
    cases.push_back({std::string("--kernel ") + name + " --neighbours " + std::to_string(p.neighbours) +
                         " --preservation " + (kind == KernelKind::Blur ? "1" : "0.95") + " --storage " +
                         to_string(p.storage),
                     p});
  }
  SimulationParams visibility = cases.back().params;
  visibility.visibility = true;
  visibility.visibility_threshold = 0.6f;
  cases.push_back({cases.back().options + " --visibility --visibility-threshold 0.6", visibility});
  for (const Case& c : cases) {
    const fs::path dir = fresh_dir("ref");
    const CommandResult r =
        run("simulate builtin:corridor --volume diffusion --resolution 20 --updates 30 --sources lights " + c.options +
            " --out " + dir.string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    std::string header;
    const auto got = read_npy_float(dir / "light.npy", header);
    ReferenceSimulation ref(grid, solid, c.params);
    ref.set_lights(scene.lights);
    ref.reset();
    ref.step(30);
    const auto want = ref.light_flat();
    ASSERT_EQ(got.size(), want.size()) << header;
    float largest = 0.0f;
    double worst = 0.0;
    for (std::size_t i = 0; i < got.size(); ++i) {
      largest = std::max(largest, want[i]);
      worst = std::max(worst, static_cast<double>(std::fabs(got[i] - want[i])));
    }
    EXPECT_GT(largest, 0.0f);
    EXPECT_LE(worst, (c.params.storage == Storage::Half ? 2e-3 : 1e-5) * largest) << c.options;
    fs::remove_all(dir);
  }
}

TEST(Cli, BadRequestsFailWithAMessageAndTouchNothing) {
  const fs::path dir = fresh_dir("bad");
  fs::create_directories(dir);
  {
    std::ofstream keep(dir / "light.npy");
    keep << "previous";
  }
  std::ofstream(dir / "plainfile") << "x";
  const std::string out = " --out " + dir.string();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"simulate --kernel sharpen" + out, "unknown kernel 'sharpen'"},
      {"simulate --neighbours 7" + out, "neighbours 7"},
      {"simulate --preservation 0" + out, "preservation"},
      {"simulate --preservation 1.5" + out, "preservation"},
      {"simulate --storage double" + out, "storage 'double'"},
      {"simulate --grid 0,5,5" + out, "--grid"},
      {"simulate --grid 5,5" + out, "--grid"},
      {"simulate --resolution 2" + out, "--resolution"},
      {"simulate --light 1,2,3" + out, "--light"},
      {"simulate --light 1,2,3,nan,1,1" + out, "--light"},
      {"simulate --light 1,2,3,-1,1,1" + out, "negative"},
      {"simulate builtin:nope" + out, "nope"},
      {"simulate /nonexistent/scene.gltf" + out, "/nonexistent/scene.gltf"},
      {"simulate --updates -3" + out, "--updates"},
      {"simulate --voxelizer gpu" + out, "--voxelizer"},
      {"simulate --visibility --visibility-threshold 1.5" + out, "--visibility-threshold"},
      {"simulate --kernel directional --visibility" + out, "--visibility is for the diffusion, not the gather volume"},
      {"simulate --volume diffusion --rays 8" + out, "--rays is for the gather volume, not the diffusion"},
      {"simulate --volume gather --kernel final" + out, "--kernel final is a kernel of the diffusion"},
      {"simulate --out " + (dir / "plainfile").string(), "not a directory"},
      {"simulate --platform 99" + out, "platform 99 does not exist: the platforms with devices, which `irvol devices`"},
      {"simulate --grid 16384,16384,16384" + out, "MiB"},
  };
  for (const auto& [arguments, expected] : cases) {
    const CommandResult r = run(arguments);
    EXPECT_NE(r.exit_code, 0) << arguments;
    EXPECT_LT(r.exit_code, 128) << "crashed: " << arguments << "\n" << r.output;
    EXPECT_NE(r.output.find(expected), std::string::npos) << arguments << "\n" << r.output;
  }
  std::ifstream kept(dir / "light.npy");
  std::string content;
  kept >> content;
  EXPECT_EQ(content, "previous") << "a failed run must leave existing output untouched";
  EXPECT_FALSE(fs::exists(dir / "grid.json"));
  fs::remove_all(dir);
}

TEST(Cli, DeviceSelectionFromTheEnvironment) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const fs::path dir = fresh_dir("env");
  const CommandResult ok = run("simulate --resolution 12 --updates 2 --out " + dir.string(), "IRVOL_DEVICE=0.0");
  EXPECT_EQ(ok.exit_code, 0) << ok.output;
  const CommandResult junk = run("simulate --resolution 12", "IRVOL_DEVICE=first");
  EXPECT_NE(junk.exit_code, 0);
  EXPECT_NE(junk.output.find("IRVOL_DEVICE"), std::string::npos) << junk.output;
  const CommandResult missing = run("simulate --resolution 12", "IRVOL_DEVICE=0.99");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.output.find("device 99"), std::string::npos) << missing.output;
  fs::remove_all(dir);
}

TEST(Cli, DeviceFailuresDuringARunNameTheCall) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const fs::path dir = fresh_dir("fault");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"IRVOL_INJECT_FAULT=alloc:0", "clCreateBuffer: CL_MEM_OBJECT_ALLOCATION_FAILURE"},
      {"IRVOL_INJECT_FAULT=alloc:3", "clCreateBuffer: CL_MEM_OBJECT_ALLOCATION_FAILURE"},
      {"IRVOL_INJECT_FAULT=enqueue:0", "clEnqueueNDRangeKernel: CL_OUT_OF_RESOURCES"},
      {"IRVOL_INJECT_FAULT=enqueue:40:-5", "clEnqueueNDRangeKernel: CL_OUT_OF_RESOURCES (running an update)"},
      {"IRVOL_INJECT_FAULT=enqueue:40:-4", "CL_MEM_OBJECT_ALLOCATION_FAILURE"},
  };
  for (const auto& [environment, expected] : cases) {
    const CommandResult r = run(
        "simulate --volume diffusion --resolution 16 --updates 100 --sources lights --visibility --out " + dir.string(),
        environment);
    EXPECT_EQ(r.exit_code, 1) << environment << "\n" << r.output;
    EXPECT_NE(r.output.find(expected), std::string::npos) << environment << "\n" << r.output;
    EXPECT_FALSE(fs::exists(dir / "light.npy")) << "nothing may be written after a failure";
  }
  fs::remove_all(dir);
}

TEST(Cli, KernelBuildFailureShowsTheBuildLog) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  // IRVOL_KERNEL_DIR loads kernels from disk: a copy with a syntax error in diffuse.cl must fail to build.
  const fs::path dir = fresh_dir("kernels");
  fs::create_directories(dir);
  for (const auto& entry : fs::directory_iterator(fs::path(IRVOL_SOURCE_DIR) / "kernels")) {
    fs::copy_file(entry.path(), dir / entry.path().filename());
  }
  std::ofstream(dir / "diffuse.cl", std::ios::app) << "\n__kernel void broken( { this is not OpenCL C }\n";
  const CommandResult r =
      run("simulate --volume diffusion --resolution 12 --updates 1", "IRVOL_KERNEL_DIR=" + dir.string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_LT(r.exit_code, 128) << r.output;
  EXPECT_NE(r.output.find("clBuildProgram"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("build log"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("diffuse.cl"), std::string::npos) << r.output;
  fs::remove_all(dir);
}

TEST(Cli, LightOptionTakesPointSpotAndDirectionalLights) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const fs::path dir = fresh_dir("light-forms");
  const CommandResult r =
      run("simulate builtin:cornell --volume diffusion --resolution 12 --updates 1 --sources lights "
          "--light point:278,300,279,5,5,5,range=400 "
          "--light spot:278,500,279,0,-2,0,10,10,10,20,45 --light directional:0,-1,0,1,2,3 --light 150,400,450,1,1,1 "
          "--out " +
          dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(dir / "grid.json");
  const nlohmann::json grid = nlohmann::json::parse(in);
  const nlohmann::json& lights = grid.at("lights");
  ASSERT_EQ(lights.size(), 4u) << grid.dump(2);
  EXPECT_EQ(lights[0].at("type"), "point");
  EXPECT_FLOAT_EQ(lights[0].at("range").get<float>(), 400.0f);
  EXPECT_FALSE(lights[0].contains("direction"));
  EXPECT_EQ(lights[1].at("type"), "spot");
  EXPECT_EQ(lights[1].at("direction"), nlohmann::json({0.0, -1.0, 0.0}));
  EXPECT_NEAR(lights[1].at("innerConeAngle").get<double>(), 20.0 * M_PI / 180.0, 1e-6);
  EXPECT_NEAR(lights[1].at("outerConeAngle").get<double>(), M_PI / 4.0, 1e-6);
  EXPECT_FALSE(lights[1].contains("range"));
  EXPECT_TRUE(lights[1].at("injected").get<bool>());
  EXPECT_NE(lights[1].at("note").get<std::string>().find("do not model its cone"), std::string::npos);
  EXPECT_EQ(lights[2].at("type"), "directional");
  EXPECT_EQ(lights[2].at("direction"), nlohmann::json({0.0, -1.0, 0.0}));
  EXPECT_EQ(lights[2].at("color"), nlohmann::json({1.0, 2.0, 3.0}));
  EXPECT_FALSE(lights[2].at("injected").get<bool>());
  EXPECT_NE(lights[2].at("note").get<std::string>().find("directional light has no position"), std::string::npos);
  EXPECT_EQ(lights[3].at("type"), "point");
  EXPECT_EQ(lights[3].value("note", "").find("model"), std::string::npos) << "a point light loses nothing";
  EXPECT_NE(r.output.find("irvol: light 2: directional light has no position"), std::string::npos) << r.output;
  fs::remove_all(dir);
}

TEST(Cli, OptionValuesAreCheckedWhenParsedNamingOptionValueAndExpectation) {
  // Refused while parsing, before any device, scene or output is touched: exit status 1, one message naming
  // the option, the value given and what it expects (enumerations list their names, numbers their range).
  const fs::path dir = fresh_dir("parse");
  const std::string out = " --out " + dir.string();
  const std::string png = " --out " + (dir / "image.png").string();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"simulate --kernel 0" + out, "--kernel: unknown kernel '0': expected blur, contribution, final or directional"},
      {"simulate --kernel directional --rays 0" + out, "--rays 0: expected 1 to 4096"},
      {"simulate --kernel directional --probe-rays 5000" + out, "--probe-rays 5000: expected 1 to 4096"},
      {"simulate --kernel directional --lattice-stride 1" + out, "--lattice-stride 1: expected 2 to 64"},
      {"simulate --storage HALF" + out, "--storage: unknown storage 'HALF': expected float or half"},
      {"simulate --voxelizer gpu" + out, "--voxelizer: unknown voxelizer 'gpu': expected device or cpu"},
      {"simulate --resolution 99999999999" + out, "--resolution 99999999999: expected 3 to 16384 cells"},
      {"simulate --neighbours x" + out, "--neighbours x: expected 6, 18 or 26"},
      {"simulate --preservation abc" + out, "--preservation abc: expected a value in (0, 1]"},
      {"simulate --updates 99999999999" + out, "--updates 99999999999: expected 0 or more"},
      {"simulate --converge 0" + out, "--converge 0: expected a positive tolerance"},
      {"simulate --converge -1" + out, "--converge -1: expected a positive tolerance"},
      {"simulate --png " + (dir / "slices.jpg").string(),
       "--png " + (dir / "slices.jpg").string() + ": irvol writes png there"},
      {"render --out " + (dir / "image.jpg").string(),
       "--out " + (dir / "image.jpg").string() + ": irvol writes png there"},
      {"render --hdr " + (dir / "image.hdr").string() + png, "irvol writes exr there; name the file *.exr"},
      {"frobnicate" + out, "unknown command 'frobnicate': expected one of devices, simulate, render, view"},
      {"simulate --no-such-option" + out, "(irvol simulate --help lists its options)"},
      {"simulate --light 0,0,0,1,1,1 --light 1,2" + out, "--light '1,2': expected x,y,z,r,g,b"},
      {"simulate --light spot:0,0,0,0,-1,0,1,1,1,10" + out,
       "--light 'spot:0,0,0,0,-1,0,1,1,1,10': expected spot:x,y,z,dx,dy,dz,r,g,b,inner,outer"},
      {"simulate --light spot:0,0,0,0,-1,0,1,1,1,0,91" + out,
       "--light 'spot:0,0,0,0,-1,0,1,1,1,0,91': cone angles must satisfy 0 <= inner < outer <= 90 (degrees)"},
      {"simulate --light directional:0,0,0,1,1,1" + out,
       "--light 'directional:0,0,0,1,1,1': the direction must not be zero"},
      {"simulate --light directional:0,-1,0,1,1,1,range=3" + out, "a directional light has no range"},
      {"simulate --light sun:0,-1,0,1,1,1" + out, "--light 'sun:0,-1,0,1,1,1': unknown light type 'sun'"},
      {"simulate --light point:0,0,0,1,1,1,range=x" + out, "range 'x': 'x' is not a finite number"},
      {"simulate --light point:0,0,0,1,1,1,range=0" + out, "range=0 must be positive"},
      {"render --lighting sun" + png, "--lighting: unknown lighting 'sun': expected volume, direct or both"},
      {"render --tone-map x" + png, "--tone-map: unknown tone map 'x': expected filmic, reinhard or clamp"},
      {"render --slice-content foo" + png, "unknown slice content 'foo': expected light, solid or visibility"},
      {"render --width abc" + png, "--width abc: expected 1 to 16384 pixels"},
      {"render --slice w" + png, "--slice 'w': expected x, y or z"},
      {"compare --camera 1,2" + out, "--camera '1,2': expected six numbers ex,ey,ez,tx,ty,tz"},
      {"compare --variants final,bogus" + out, "--variants: unknown variant 'bogus'"},
      {"radiosity --max-shots -1" + out, "--max-shots -1: expected 0 or more"},
      {"view --updates-per-frame 65 --frames 1", "--updates-per-frame 65: expected 0 to 64"},
  };
  for (const auto& [arguments, expected] : cases) {
    const CommandResult r = run(arguments);
    EXPECT_EQ(r.exit_code, 1) << arguments << "\n" << r.output;
    EXPECT_NE(r.output.find("irvol: error: "), std::string::npos) << arguments << "\n" << r.output;
    EXPECT_NE(r.output.find(expected), std::string::npos) << arguments << "\n" << r.output;
    EXPECT_EQ(r.output.find("irvol: light"), std::string::npos) << "refused only after some work: " << arguments;
  }
  EXPECT_FALSE(fs::exists(dir)) << "a refused option must not create the output directory";
  // --help lists an enumeration's names.
  const CommandResult help = run("simulate --help");
  EXPECT_EQ(help.exit_code, 0) << help.output;
  EXPECT_NE(help.output.find("{blur,contribution,final,directional}"), std::string::npos) << help.output;
  EXPECT_NE(help.output.find("{float,half}"), std::string::npos) << help.output;
}

// The surfaces model writes the surface cells' albedo, direct light and normal, and records its sources.
TEST(Cli, SurfacesModelWritesItsSurfaceCells) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const fs::path dir = fresh_dir("surfaces");
  const CommandResult r =
      run("simulate builtin:cornell --volume diffusion --resolution 24 --sources surfaces --bounces 2 --updates 200 "
          "--out " +
          dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("sources surfaces"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("2 bounces"), std::string::npos) << r.output;
  std::ifstream in(dir / "grid.json");
  const nlohmann::json grid = nlohmann::json::parse(in);
  EXPECT_EQ(grid.at("sources"), "surfaces");
  EXPECT_EQ(grid.at("bounces"), 2);
  EXPECT_EQ(grid.at("gathers"), 1);
  const std::size_t surface_cells = grid.at("surfaceCells").get<std::size_t>();
  ASSERT_GT(surface_cells, 0u);
  EXPECT_GT(grid.at("reflectedPower").get<double>(), grid.at("firstBouncePower").get<double>());
  std::string header;
  const std::vector<float> albedo = read_npy_float(dir / "albedo.npy", header);
  const std::vector<float> direct = read_npy_float(dir / "direct.npy", header);
  const std::vector<float> normal = read_npy_float(dir / "normal.npy", header);
  const std::vector<float> light = read_npy_float(dir / "light.npy", header);
  ASSERT_EQ(albedo.size(), light.size());
  ASSERT_EQ(direct.size(), light.size());
  ASSERT_EQ(normal.size(), light.size());
  std::size_t with_albedo = 0, lit = 0;
  for (std::size_t c = 0; c < albedo.size(); c += 3) {
    const bool surface = albedo[c] > 0.0f || albedo[c + 1] > 0.0f || albedo[c + 2] > 0.0f;
    with_albedo += surface;
    lit += direct[c] + direct[c + 1] + direct[c + 2] > 0.0f;
    const float length2 = normal[c] * normal[c] + normal[c + 1] * normal[c + 1] + normal[c + 2] * normal[c + 2];
    if (surface) {
      EXPECT_NEAR(length2, 1.0f, 1e-4f) << "cell " << c / 3;
    } else {
      EXPECT_EQ(length2, 0.0f) << "cell " << c / 3;
      EXPECT_EQ(direct[c] + direct[c + 1] + direct[c + 2], 0.0f) << "cell " << c / 3;
    }
  }
  // A cell holds one surface cell, or two (an edge's two faces), and the arrays give its first.
  EXPECT_LE(with_albedo, surface_cells);
  EXPECT_GE(2 * with_albedo, surface_cells);
  EXPECT_GT(lit, with_albedo / 4);  // the light quad lights the floor, the walls and the blocks' tops
  fs::remove_all(dir);
}

// Each source model runs with its own preservation factor unless one is given; with --converge the surfaces
// model's settled volume is power-balanced, and grid.json records the balance; without it, the summary says so.
TEST(Cli, SurfacesModelIsBalancedWithItsOwnPreservation) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  const fs::path dir = fresh_dir("balance");
  const auto grid_of = [&](const std::string& options) {
    const CommandResult r =
        run("simulate builtin:cornell --volume diffusion --resolution 16 " + options + " --out " + dir.string());
    EXPECT_EQ(r.exit_code, 0) << r.output;
    std::ifstream in(dir / "grid.json");
    return std::make_pair(nlohmann::json::parse(in), r.output);
  };
  const auto [balanced, balanced_output] = grid_of("--converge 1e-4 --updates 4000");
  EXPECT_EQ(balanced.at("preservation"), 1.0);
  EXPECT_EQ(balanced.at("balanced"), true) << balanced_output;
  EXPECT_GT(balanced.at("rebalances").get<int>(), 0);
  for (const auto& k : balanced.at("balance")) {
    // Below 1 in the Cornell box (the lookup over-weights the bright surfaces); above 0 always.
    EXPECT_GT(k.get<double>(), 0.3);
    EXPECT_LT(k.get<double>(), 1.0);
  }
  EXPECT_NE(balanced_output.find(", balance "), std::string::npos) << balanced_output;
  const auto [unbalanced, unbalanced_output] = grid_of("--updates 50");
  EXPECT_EQ(unbalanced.at("rebalances"), 0);
  EXPECT_EQ(unbalanced.at("balance"), nlohmann::json({1.0, 1.0, 1.0}));
  EXPECT_NE(unbalanced_output.find("not balanced: needs --converge"), std::string::npos) << unbalanced_output;
  const auto [lights, lights_output] = grid_of("--sources lights --updates 10");
  EXPECT_NEAR(lights.at("preservation").get<double>(), 0.999, 1e-6);
  const auto [given, given_output] = grid_of("--preservation 0.99 --updates 10");
  EXPECT_NEAR(given.at("preservation").get<double>(), 0.99, 1e-6);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace irvol
