#include <chrono>
#include <filesystem>
#include <iostream>

#include "commands.hpp"
#include "irvol/io.hpp"
#include "simulation_options.hpp"
#include "slices.hpp"

namespace irvol::cli {

namespace {

struct SimulateOptions {
  SimulationOptions simulation;
  PlaybackOptions playback;
  std::string out;
  std::string png;
  const CLI::App* command = nullptr;
};

int run_simulate(const SimulateOptions& options) {
  const auto started = std::chrono::steady_clock::now();
  const SimulationOptions& o = options.simulation;
  o.check_combinations();
  options.playback.check(o, *options.command);
  // Refuse an unwritable output before doing any work, and a misnamed one before creating any folder.
  if (!options.png.empty()) check_output_extension(options.png, "--png", ".png");
  if (!options.out.empty()) ensure_writable_directory(options.out);
  if (!options.png.empty()) ensure_parent_writable(options.png);

  SimulationOptions posed = o;
  if (options.playback.frames > 0) posed.time = options.playback.time_of(o, 0);
  Volume volume = prepare_volume(posed);
  const double preparation_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  const std::vector<PlayedFrame> frames = play_frames(volume, posed, options.playback);
  const VolumeRun run = run_volume(volume, o);
  if (!options.out.empty()) {
    if (!frames.empty()) {
      write_file_atomic((std::filesystem::path(options.out) / "frames.json").string(),
                        frames_json(volume, frames, options.playback, preparation_seconds));
    }
    volume.write_grid_files(options.out, run,
                            std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
  }
  if (!options.png.empty()) {
    write_file_atomic(options.png, png_bytes(light_slices_image(volume)));
  }
  std::cout << volume.summary(run);
  if (!frames.empty()) std::cout << " after " << frames.size() << " frames played";
  if (!options.out.empty()) std::cout << "; wrote " << options.out;
  if (!options.png.empty()) std::cout << (options.out.empty() ? "; wrote " : " and ") << options.png;
  std::cout << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_simulate_command(CLI::App& app) {
  auto options = std::make_shared<SimulateOptions>();
  CLI::App* cmd =
      app.add_subcommand("simulate", "voxelize a scene, carry its light through the grid (the gather volume, or --volume diffusion), write the volume");
  options->simulation.add_to(*cmd);
  options->playback.add_to(*cmd);
  options->command = cmd;
  cmd->add_option("--out", options->out,
                  "directory for light.npy, solid.npy and grid.json (and frames.json with --frames)");
  cmd->add_option("--png", options->png, "write false-colour slices of the light to this PNG");
  return [options] { return run_simulate(*options); };
}

}  // namespace irvol::cli
