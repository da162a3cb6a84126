// The viewer under an Xvfb it starts itself (xvfb-run -a picks a free display): a scripted run writes its
// screenshot, which agrees with `irvol render` of the same view and the same number of updates; without a
// display it refuses with a message.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>

#include "animated_scene.hpp"
#include "image_compare.hpp"
#include "test_support.hpp"

namespace irvol {
namespace {

namespace fs = std::filesystem;

bool have_xvfb_run() {
  return std::system("command -v xvfb-run >/dev/null 2>&1 && command -v Xvfb >/dev/null 2>&1") == 0;
}

TEST(Viewer, ScriptedFramesScreenshotAgreesWithRender) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_xvfb_run()) GTEST_SKIP() << "xvfb-run / Xvfb not installed (scripts/setup.sh installs xvfb and xauth)";
  const fs::path dir = test::output_dir("viewer");
  const fs::path shot = dir / "view.png";
  const fs::path rendered = dir / "render.png";
  fs::remove(shot);
  const std::string exe = IRVOL_EXE;
  const std::string common = " builtin:cornell --volume diffusion --resolution 32 --width 192 --height 192";
  // 400 updates before the first frame and one per frame: after 30 frames the volume has had 430, as the render.
  const test::CommandResult view =
      test::run_command("xvfb-run -a -s '-screen 0 320x320x24 -nolisten tcp' " + exe + " view" + common +
                        " --updates 400 --updates-per-frame 1 --frames 30 --screenshot " + shot.string());
  if (view.exit_code != 0 && view.output.find("no OpenGL") != std::string::npos) {
    GTEST_SKIP() << "Xvfb offers no OpenGL 3.3 core context: " << view.output;
  }
  ASSERT_EQ(view.exit_code, 0) << view.output;
  EXPECT_NE(view.output.find("viewed 30 frames"), std::string::npos) << view.output;
  EXPECT_NE(view.output.find("host copy"), std::string::npos) << view.output;
  const test::CommandResult render =
      test::run_command(exe + " render" + common + " --updates 430 --out " + rendered.string());
  ASSERT_EQ(render.exit_code, 0) << render.output;

  const Image a = test::read_png(shot);
  const Image b = test::read_png(rendered);
  ASSERT_EQ(a.width, 192) << "unreadable screenshot " << shot;
  const test::ImageDifference d = test::compare_images(a, b, 24);
  ASSERT_TRUE(d.same_size);
  const bool pass = d.mean_abs <= 1.5 && d.fraction_over <= 0.005;
  if (!pass) write_file_atomic(dir / "diff.png", png_bytes(d.diff));
  EXPECT_TRUE(pass) << "viewer vs render: mean |difference| " << d.mean_abs
                    << ", pixels over 24: " << d.fraction_over * 100 << "%, largest " << d.max_abs << "; see " << dir;
}

/// Runs a scripted `irvol view` of the Cornell box under Xvfb with `arguments`; skips without a device, Xvfb or
/// OpenGL 3.3, fails unless it exits 0 with a readable, lit screenshot.
test::CommandResult scripted_view(const std::string& name, const std::string& arguments) {
  const fs::path dir = test::output_dir("viewer");
  const fs::path shot = dir / (name + ".png");
  fs::remove(shot);
  test::CommandResult view = test::run_command(
      "xvfb-run -a -s '-screen 0 320x320x24 -nolisten tcp' " + std::string(IRVOL_EXE) +
      " view builtin:cornell --resolution 24 --width 128 --height 128 " + arguments + " --screenshot " + shot.string());
  if (view.exit_code != 0 && view.output.find("no OpenGL") != std::string::npos) {
    view.exit_code = -2;  // the caller skips
    return view;
  }
  EXPECT_EQ(view.exit_code, 0) << view.output;
  if (view.exit_code != 0) return view;
  const Image image = test::read_png(shot);
  EXPECT_EQ(image.width, 128) << "unreadable screenshot " << shot;
  double sum = 0.0;
  for (const std::uint8_t v : image.rgb) sum += v;
  EXPECT_GT(sum / static_cast<double>(std::max<std::size_t>(image.rgb.size(), 1)), 10.0) << "dark screenshot " << shot;
  return view;
}

// The surfaces model with all bounces: a gather after every frame's updates.
TEST(Viewer, ScriptedFramesWithSurfaces) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_xvfb_run()) GTEST_SKIP() << "xvfb-run / Xvfb not installed (scripts/setup.sh installs xvfb and xauth)";
  const test::CommandResult view =
      scripted_view("surfaces", "--volume diffusion --sources surfaces --bounces 0 --updates 60 --updates-per-frame 4 --frames 10");
  if (view.exit_code == -2) GTEST_SKIP() << "Xvfb offers no OpenGL 3.3 core context: " << view.output;
  EXPECT_NE(view.output.find("viewed 10 frames"), std::string::npos) << view.output;
  EXPECT_NE(view.output.find("; sources surfaces: "), std::string::npos) << view.output;
  EXPECT_NE(view.output.find(" 10 gathers in the viewer"), std::string::npos) << view.output;
}

// A roaming point light with surfaces and two bounces: its direct light is computed every frame, and the one
// gather of each bounce still runs while it moves (24 cells: a bounce is 48 updates, 6 frames of 8).
TEST(Viewer, ScriptedRoamingLightWithSurfaces) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_xvfb_run()) GTEST_SKIP() << "xvfb-run / Xvfb not installed (scripts/setup.sh installs xvfb and xauth)";
  const test::CommandResult view =
      scripted_view("roaming",
                    "--volume diffusion --sources surfaces --bounces 2 --light 278,400,279.5,250983,149977,37586 --roam "
                    "--updates 60 --updates-per-frame 8 --frames 12");
  if (view.exit_code == -2) GTEST_SKIP() << "Xvfb offers no OpenGL 3.3 core context: " << view.output;
  EXPECT_NE(view.output.find("viewed 12 frames"), std::string::npos) << view.output;
  EXPECT_NE(view.output.find("in each of 12 frames, 2 gathers in the viewer"), std::string::npos) << view.output;
}

// The gather volume in the viewer: settled before the first frame, one bounce per frame after it (which
// changes it by under 1e-4), so its screenshot agrees with `irvol render --kernel directional` of the same view.
TEST(Viewer, ScriptedDirectionalAgreesWithRender) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_xvfb_run()) GTEST_SKIP() << "xvfb-run / Xvfb not installed (scripts/setup.sh installs xvfb and xauth)";
  const fs::path dir = test::output_dir("viewer");
  const fs::path shot = dir / "directional-view.png";
  const fs::path rendered = dir / "directional-render.png";
  fs::remove(shot);
  const std::string exe = IRVOL_EXE;
  const std::string common = " builtin:cornell --kernel directional --resolution 24 --width 160 --height 160";
  const test::CommandResult view =
      test::run_command("xvfb-run -a -s '-screen 0 320x320x24 -nolisten tcp' " + exe + " view" + common +
                        " --updates-per-frame 1 --frames 6 --screenshot " + shot.string());
  if (view.exit_code != 0 && view.output.find("no OpenGL") != std::string::npos) {
    GTEST_SKIP() << "Xvfb offers no OpenGL 3.3 core context: " << view.output;
  }
  ASSERT_EQ(view.exit_code, 0) << view.output;
  EXPECT_NE(view.output.find("gather: 6 bounces in the viewer"), std::string::npos) << view.output;
  const test::CommandResult render = test::run_command(exe + " render" + common + " --out " + rendered.string());
  ASSERT_EQ(render.exit_code, 0) << render.output;
  EXPECT_NE(render.output.find("directional lookup"), std::string::npos) << render.output;
  const test::ImageDifference d = test::compare_images(test::read_png(shot), test::read_png(rendered), 24);
  ASSERT_TRUE(d.same_size);
  const bool pass = d.mean_abs <= 1.5 && d.fraction_over <= 0.005;
  if (!pass) write_file_atomic(dir / "directional-diff.png", png_bytes(d.diff));
  EXPECT_TRUE(pass) << "viewer vs render: mean |difference| " << d.mean_abs
                    << ", pixels over 24: " << d.fraction_over * 100 << "%, largest " << d.max_abs << "; see " << dir;
}

// A roaming point light with the gather volume (the default): its direct light every frame, a bounce every frame.
TEST(Viewer, ScriptedRoamingLightWithDirectional) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_xvfb_run()) GTEST_SKIP() << "xvfb-run / Xvfb not installed (scripts/setup.sh installs xvfb and xauth)";
  const test::CommandResult view = scripted_view(
      "roaming-directional",
      "--light 278,400,279.5,250983,149977,37586 --roam --updates-per-frame 1 --frames 8");
  if (view.exit_code == -2) GTEST_SKIP() << "Xvfb offers no OpenGL 3.3 core context: " << view.output;
  EXPECT_NE(view.output.find("viewed 8 frames"), std::string::npos) << view.output;
  EXPECT_NE(view.output.find("in each of 8 frames"), std::string::npos) << view.output;
  EXPECT_NE(view.output.find("gather: 8 bounces in the viewer"), std::string::npos) << view.output;
}

// A file's animation played in the viewer (a block carried by an animated parent node): every frame moves the
// volume's geometry, and after 30 frames (1/30 s each) the screenshot agrees with `irvol render --frames` ending at
// the same time and settled there, within what one bounce per frame leaves behind the moving block.
TEST(Viewer, PlaysAFilesAnimationAndTheVolumeFollows) {
  if (test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!have_xvfb_run()) GTEST_SKIP() << "xvfb-run / Xvfb not installed (scripts/setup.sh installs xvfb and xauth)";
  const fs::path dir = test::output_dir("viewer") / "animation";
  fs::create_directories(dir);
  const fs::path scene = test::write_carried_block_scene(dir);
  const fs::path shot = dir / "played.png";
  const fs::path rendered = dir / "rendered.png";
  fs::remove(shot);
  const std::string exe = IRVOL_EXE;
  const std::string common = " " + scene.string() + " --resolution 24 --width 128 --height 96";
  const test::CommandResult view =
      test::run_command("xvfb-run -a -s '-screen 0 320x320x24 -nolisten tcp' " + exe + " view" + common +
                        " --play --frames 30 --screenshot " + shot.string());
  if (view.exit_code != 0 && view.output.find("no OpenGL") != std::string::npos) {
    GTEST_SKIP() << "Xvfb offers no OpenGL 3.3 core context: " << view.output;
  }
  ASSERT_EQ(view.exit_code, 0) << view.output;
  EXPECT_NE(view.output.find("geometry moved in 30 frames"), std::string::npos) << view.output;
  EXPECT_NE(view.output.find("animations at 1.00 s"), std::string::npos) << view.output;
  const test::CommandResult render =
      test::run_command(exe + " render" + common + " --frames 31 --fps 30 --out " + rendered.string());
  ASSERT_EQ(render.exit_code, 0) << render.output;
  const test::ImageDifference d = test::compare_images(test::read_png(shot), test::read_png(rendered), 24);
  ASSERT_TRUE(d.same_size);
  const bool pass = d.mean_abs <= 2.0 && d.fraction_over <= 0.01;
  if (!pass) write_file_atomic(dir / "diff.png", png_bytes(d.diff));
  EXPECT_TRUE(pass) << "played vs rendered: mean |difference| " << d.mean_abs
                    << ", pixels over 24: " << d.fraction_over * 100 << "%, largest " << d.max_abs << "; see " << dir;
  // The first frame's image differs: the block has moved.
  const test::ImageDifference moved =
      test::compare_images(test::read_png(dir / "rendered-0000.png"), test::read_png(rendered), 24);
  EXPECT_GT(moved.fraction_over, 0.002) << "the block must have moved in 1 s";
}

TEST(Viewer, WithoutADisplayFailsWithAMessage) {
  const test::CommandResult r =
      test::run_command("env -u DISPLAY -u WAYLAND_DISPLAY " + std::string(IRVOL_EXE) + " view --frames 1");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("no display"), std::string::npos) << r.output;
}

TEST(Viewer, BadOptionsFailWithAMessage) {
  const std::string exe = IRVOL_EXE;
  for (const auto& [arguments, message] :
       {std::pair<std::string, std::string>{"view --screenshot x.png", "--frames"},
        std::pair<std::string, std::string>{"view --updates-per-frame -1 --frames 1", "--updates-per-frame"},
        std::pair<std::string, std::string>{"view missing.gltf --frames 1", "missing.gltf"}}) {
    const test::CommandResult r = test::run_command("env DISPLAY=:0 " + exe + " " + arguments);
    EXPECT_EQ(r.exit_code, 1) << arguments << "\n" << r.output;
    EXPECT_TRUE(r.output.find(message) != std::string::npos || r.output.find("no display") != std::string::npos)
        << arguments << "\n"
        << r.output;
  }
}

}  // namespace
}  // namespace irvol
