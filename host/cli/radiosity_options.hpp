// The options `irvol radiosity` and `irvol compare` share, and the files both write.
#pragma once
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "irvol/radiosity.hpp"

namespace irvol::cli {

/// --patch-size, --tolerance, --max-shots, --samples, with the library's defaults.
struct RadiosityCliOptions {
  float patch_size = 0.0f;
  double tolerance = RadiosityOptions{}.tolerance;
  int max_shots = RadiosityOptions{}.max_shots;
  int samples = RadiosityOptions{}.samples_per_side;

  void add_to(CLI::App& app);
  /// Throws UsageError naming a bad value.
  void validate() const;
  /// The library's options, with a progress bar on stderr when it is a terminal.
  RadiosityOptions options() const;
};

/// Writes DIR/patches.csv (one row per patch) and returns the summary that goes into DIR/radiosity.json.
nlohmann::json write_patches_csv(const std::filesystem::path& dir, const RadiositySolution& solution);

/// The contents of radiosity.json: counts, convergence, timing and the estimator used.
nlohmann::json radiosity_json(const Scene& scene, const RadiositySolution& solution, const RadiosityCliOptions& options);

/// "radiosity: N patches (size S), K shots, unshot U % of emitted (converged), R rays in T s"
std::string radiosity_summary(const RadiositySolution& solution);

}  // namespace irvol::cli
