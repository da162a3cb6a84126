// irvol: the command line. Thin: parsing and printing here, everything else in the library.
#include <iostream>

#include "commands.hpp"
#include "irvol/error.hpp"

int main(int argc, char** argv) {
  CLI::App app{"irvol: dynamic irradiance volumes (volumetric indirect illumination) in OpenCL"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "irvol 0.1.0");
  std::function<int()> devices = irvol::cli::add_devices_command(app);
  std::function<int()> simulate = irvol::cli::add_simulate_command(app);
  std::function<int()> render = irvol::cli::add_render_command(app);
  std::function<int()> view = irvol::cli::add_view_command(app);
  std::function<int()> radiosity = irvol::cli::add_radiosity_command(app);
  std::function<int()> compare = irvol::cli::add_compare_command(app);
  std::function<int()> pathtrace = irvol::cli::add_pathtrace_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0 as CLI11 prints them; every real parse error is one line and status 1, as
    // for any other refusal (CLI11's own codes, 100 and up, would look like crashes to a caller).
    if (e.get_exit_code() == 0) return app.exit(e);
    // The help that lists what was wrong: the command's options, or the commands themselves.
    const std::vector<CLI::App*> parsed = app.get_subcommands();
    if (parsed.empty() && argc > 1 && argv[1][0] != '-') {
      std::string names;
      for (const CLI::App* command : app.get_subcommands({})) names += (names.empty() ? "" : ", ") + command->get_name();
      std::cerr << "irvol: error: unknown command '" << argv[1] << "': expected one of " << names
                << " (irvol --help says what each does)\n";
      return 1;
    }
    std::cerr << "irvol: error: " << e.what() << " ("
              << (parsed.empty() ? std::string("irvol --help lists the commands")
                                 : "irvol " + parsed.front()->get_name() + " --help lists its options")
              << ")\n";
    return 1;
  }
  try {
    if (app.got_subcommand("devices")) return devices();
    if (app.got_subcommand("simulate")) return simulate();
    if (app.got_subcommand("render")) return render();
    if (app.got_subcommand("view")) return view();
    if (app.got_subcommand("radiosity")) return radiosity();
    if (app.got_subcommand("compare")) return compare();
    if (app.got_subcommand("pathtrace")) return pathtrace();
  } catch (const irvol::Error& e) {
    std::cerr << "irvol: error: " << e.what() << "\n";
    return 1;
  } catch (const std::bad_alloc&) {
    std::cerr << "irvol: error: out of host memory\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "irvol: error: " << e.what() << "\n";
    return 1;
  }
  return 2;
}
