// irvol radiosity: the progressive radiosity reference on its own, written as patches.csv and radiosity.json.
#include <iostream>

#include "commands.hpp"
#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "irvol/radiosity_file.hpp"
#include "radiosity_options.hpp"
#include "simulation_options.hpp"

namespace irvol::cli {

namespace {

struct RadiosityCommandOptions {
  std::string scene = "builtin:cornell";
  std::vector<Light> lights;
  RadiosityCliOptions radiosity;
  std::string out;
};

int run_radiosity(const RadiosityCommandOptions& o) {
  if (o.out.empty()) throw UsageError("radiosity: --out DIR is required");
  ensure_writable_directory(o.out);
  const Scene scene = load_scene_with_lights(o.scene, o.lights);
  const RadiositySolution solution = solve_radiosity(scene, o.radiosity.options());
  const std::filesystem::path dir(o.out);
  write_file_atomic(dir / "patches.csv", patches_csv(solution));
  write_file_atomic(dir / "radiosity.json", radiosity_json(scene, solution, o.radiosity.solver));
  std::cout << "irvol: " << scene.name << ": " << radiosity_summary(solution) << ": " << o.out << "/patches.csv"
            << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_radiosity_command(CLI::App& app) {
  auto options = std::make_shared<RadiosityCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "radiosity", "progressive radiosity (shooting) on the scene's patches, with its lights and emissive surfaces");
  cmd->add_option("scene", options->scene, "builtin:cornell, builtin:corridor or a .gltf/.glb file")
      ->capture_default_str();
  add_light_option(*cmd, options->lights);
  options->radiosity.add_to(*cmd);
  cmd->add_option("--out", options->out, "directory for patches.csv and radiosity.json (required)");
  return [options] { return run_radiosity(*options); };
}

}  // namespace irvol::cli
