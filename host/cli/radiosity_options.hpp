// The options `irvol radiosity` and `irvol compare` share, and the summary line both print.
#pragma once
#include <string>

#include <CLI/CLI.hpp>

#include "irvol/radiosity.hpp"

namespace irvol::cli {

/// --patch-size, --tolerance, --max-shots, --samples, each checked when parsed, with the library's defaults.
struct RadiosityCliOptions {
  RadiosityOptions solver;  ///< without a progress callback

  void add_to(CLI::App& app);
  /// The solver's options, with a progress bar on stderr when it is a terminal.
  RadiosityOptions options() const;
};

/// "radiosity: N patches (size S), K shots, unshot U % of emitted (converged), R rays in T s"
std::string radiosity_summary(const RadiositySolution& solution);

}  // namespace irvol::cli
