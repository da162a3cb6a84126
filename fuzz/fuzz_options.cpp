// libFuzzer target: the command line's option parsing and value checks of `irvol simulate` (grid sizes, light
// specs, kernel, neighbourhood, preservation, storage, tolerances, device selection). The input is split at
// newlines into arguments after "simulate"; the first line, if it starts with "IRVOL_DEVICE=", sets that
// variable. Every value is checked when parsed: an input must parse into valid values, or be refused with
// CLI11's ParseError.
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <glm/vector_relational.hpp>

#include "irvol/error.hpp"
#include "simulation_options.hpp"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  std::cerr.setstate(std::ios::failbit);  // check_combinations() prints notes; thousands per second would drown the log
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::vector<std::string> arguments = {"irvol", "simulate"};
  std::string line;
  std::string device = "";
  bool first = true;
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  while (std::getline(in, line)) {
    if (first && line.rfind("IRVOL_DEVICE=", 0) == 0) {
      device = line.substr(13);
    } else {
      arguments.push_back(line);
    }
    first = false;
  }
  if (arguments.size() > 64) return 0;
  std::vector<char*> argv;
  for (std::string& a : arguments) argv.push_back(a.data());

  CLI::App app{"irvol"};
  CLI::App* simulate = app.add_subcommand("simulate");
  irvol::cli::SimulationOptions options;
  options.add_to(*simulate);
  try {
    app.parse(static_cast<int>(argv.size()), argv.data());
  } catch (const CLI::ParseError&) {
    return 0;
  }
  try {
    options.check_combinations();  // refuses options of the other engine: a clear error, not a finding
  } catch (const irvol::UsageError&) {
  }
  const irvol::SimulationParams& params = options.setup.diffusion;
  params.validate();  // throws (an uncaught exception: a finding) if parsing let a bad value through
  options.setup.gather.validate();
  if (params.neighbours != 6 && params.neighbours != 18 && params.neighbours != 26) __builtin_trap();
  if (!(params.preservation > 0.0f && params.preservation <= 1.0f)) __builtin_trap();
  if (options.setup.resolution < 3 || options.setup.resolution > 16384) __builtin_trap();
  if (options.setup.grid && (glm::any(glm::lessThan(*options.setup.grid, glm::ivec3(3))) ||
                       glm::any(glm::greaterThan(*options.setup.grid, glm::ivec3(16384))))) {
    __builtin_trap();
  }
  if (options.updates < 0) __builtin_trap();
  if (!device.empty()) {
    ::setenv("IRVOL_DEVICE", device.c_str(), 1);
    try {
      options.device.selection();
    } catch (const irvol::UsageError&) {
    }
    ::unsetenv("IRVOL_DEVICE");
  }
  return 0;
}
