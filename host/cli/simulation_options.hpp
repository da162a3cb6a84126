// The options every simulating subcommand shares (simulate, render, view, compare), parsed into the library's
// VolumeSetup; the scene loaded with the --light options, and the volume prepared and settled.
#pragma once
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <glm/vec3.hpp>

#include "commands.hpp"
#include "irvol/volume.hpp"

namespace irvol::cli {

/// What --kernel names: one of the diffusion's kernels (docs/method.md section 3) or, as a synonym of --volume
/// gather kept for scripts, "directional".
enum class VolumeKernel { Blur, Contribution, Final, Directional };
/// "blur", "contribution", "final", "directional".
std::string to_string(VolumeKernel kernel);

/// Scene, grid, voxelizer, volume and run options, with their command-line defaults; each is typed and checked
/// when parsed (a bad value is a parse error naming the option and what it expects).
struct SimulationOptions {
  std::string scene = "builtin:cornell";
  /// --time T: the scene's animations posed at T seconds (each clamped to its own range); unset: the rest pose.
  std::optional<double> time;
  /// --resolution, --grid, --fill-interior, --voxelizer, --volume (and --kernel), --rays, --probe-rays,
  /// --lattice-stride, --neighbours, --preservation, --storage, --visibility[-threshold], --sources, --bounces,
  /// --reach.
  VolumeSetup setup;
  /// Whether --preservation was given; without it, the diffusion's preservation is default_preservation(sources).
  bool preservation_given = false;
  /// The options given that only one engine reads (their names), for the refusal of the other's.
  std::vector<std::string> diffusion_options_given;
  std::vector<std::string> gather_options_given;
  /// --kernel naming the other engine than --volume: said by check_combinations().
  std::string conflict;
  int updates = 600;          ///< 0 or more; the maximum, with a tolerance
  std::optional<float> converge;  ///< --converge: a positive tolerance; unset: the engine's default
  std::vector<Light> lights;  ///< --light [TYPE:]VALUES (named "light 0", "light 1", ...): replace the scene's
  DeviceFlags device;

  /// Registers the options (and the SCENE positional) on a subcommand.
  void add_to(CLI::App& app);
  /// Refuses options the chosen engine does not read (UsageError naming them and the engine that does), and says
  /// on stderr which given options the others make meaningless (--preservation with the blur kernel).
  void check_combinations() const;
  /// What the run settles to: --converge; without it, kGatherDefaultTolerance for the gather volume with surfaces
  /// sources (it settles by default), 0 for the diffusion (exactly --updates updates).
  float tolerance() const;
};

/// What a volume of `setup` settles to with --converge `converge` (unset: not given): see
/// SimulationOptions::tolerance().
float settle_tolerance(std::optional<float> converge, const VolumeSetup& setup);

/// Loads a scene ("builtin:NAME" or a glTF path) posed at `time` (load_scene), prints its warnings to stderr, and
/// replaces its lights by `lights` when any are given: then its emissive surfaces emit nothing either (said on
/// stderr), so that the lights given are the only light. Says on stderr when a time poses nothing (the scene has
/// no animation) and when a file's animations are left in their rest pose (no time).
Scene load_scene_with_lights(const std::string& spec, const std::vector<Light>& lights,
                             std::optional<double> time = std::nullopt);

/// Adds --light (repeatable): each "[point:]x,y,z,r,g,b", "spot:x,y,z,dx,dy,dz,r,g,b,inner,outer" (degrees) or
/// "directional:dx,dy,dz,r,g,b", point and spot optionally ending in ",range=R", parsed into a Light named
/// "light N", N from 0 in order.
void add_light_option(CLI::App& app, std::vector<Light>& lights);

/// Refuses, before any work, an output file whose directory cannot be created or written (IoError).
void ensure_parent_writable(const std::string& file);

/// Refuses, before any work, an output file of `option` whose name does not end in `extension` (".png", ".exr":
/// the format irvol writes there, case aside), naming the path (UsageError). Touches nothing.
void check_output_extension(const std::string& file, const std::string& option, const std::string& extension);

/// The options' scene posed at `time` as prepare_volume loads it (--light replacing its lights), without the notes
/// and warnings loading it first said: what each played frame moves the volume to.
Scene load_posed_scene(const SimulationOptions& options, double time);

/// --frames N, --fps F and --updates-per-frame K (simulate and render): the scene's animations played from --time.
struct PlaybackOptions {
  int frames = 0;       ///< 0: no playback
  double fps = 30.0;    ///< frames per second of animation time
  std::optional<int> updates_per_frame;  ///< the diffusion's updates per frame (unset: kDefaultUpdatesPerFrame)
  static constexpr int kDefaultUpdatesPerFrame = 9;  ///< the thesis's real-time budget

  void add_to(CLI::App& app);
  /// Refuses --fps or --updates-per-frame without --frames, and --updates-per-frame with the gather volume (it runs
  /// one bounce a frame), naming the options (UsageError).
  void check(const SimulationOptions& simulation, const CLI::App& app) const;
  /// The animation time of frame k: (--time, default 0) + k / fps.
  double time_of(const SimulationOptions& simulation, int frame) const;
};

/// One played frame: its time, what moving the geometry did (nothing for frame 0, the prepared pose) and what the
/// volume's per-frame work ran.
struct PlayedFrame {
  int frame = 0;
  double time = 0.0;
  GeometryUpdate update;
  VolumeRun step;
};

/// Plays the frames: frame k poses the scene at time_of(k) (frame 0 is the pose prepared), moves the volume's
/// geometry (Volume::update_geometry) and runs its per-frame work (one gather bounce, or the diffusion's updates per
/// frame); `on_frame` follows each frame (render writes its image).
std::vector<PlayedFrame> play_frames(Volume& volume, const SimulationOptions& simulation,
                                     const PlaybackOptions& playback,
                                     const std::function<void(const PlayedFrame&)>& on_frame = {});

/// frames.json (format "irvol-frames-1", docs/formats.md) for the played frames, beside grid.json.
std::string frames_json(const Volume& volume, const std::vector<PlayedFrame>& frames, const PlaybackOptions& playback,
                        double preparation_seconds);

/// Loads the scene, opens the device and prepares the volume; prints scene warnings and the volume's notes to
/// stderr. A scene posed at a time (--time, or frames played) is fitted to the bounds of all its poses
/// (animation_bounds), so that every pose lies in the same grid.
Volume prepare_volume(const SimulationOptions& options);

/// Settles the volume as the options ask: to tolerance(), at most --updates steps.
VolumeRun run_volume(Volume& volume, const SimulationOptions& options);

}  // namespace irvol::cli
