#include "radiosity_options.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>

#include "typed_options.hpp"

namespace irvol::cli {

namespace {

/// One carriage-returned line on a terminal: progress is log(unshot) against log(tolerance), since the
/// unshot power falls roughly geometrically.
void draw_progress(const RadiosityProgress& p, double tolerance, bool done) {
  constexpr int kWidth = 30;
  if (p.couplings_done < 1.0) {
    const int filled = static_cast<int>(std::clamp(p.couplings_done, 0.0, 1.0) * kWidth);
    std::ostringstream line;
    line << "\rradiosity couplings [" << std::string(static_cast<std::size_t>(filled), '#')
         << std::string(static_cast<std::size_t>(kWidth - filled), ' ') << "] " << std::fixed << std::setprecision(0)
         << p.couplings_done * 100.0 << " % of the patches, " << p.seconds << " s   ";
    std::cerr << line.str() << std::flush;
    return;
  }
  const double fraction =
      p.unshot_fraction <= 0.0 ? 1.0 : std::clamp(std::log(p.unshot_fraction) / std::log(tolerance), 0.0, 1.0);
  const int filled = static_cast<int>(fraction * kWidth);
  std::ostringstream line;
  line << "\rradiosity shots      [" << std::string(static_cast<std::size_t>(filled), '#')
       << std::string(static_cast<std::size_t>(kWidth - filled), ' ') << "] unshot " << std::fixed
       << std::setprecision(2) << p.unshot_fraction * 100.0 << " %, " << p.shots << " shots, " << std::setprecision(0)
       << (p.seconds > 0.0 ? p.shots / p.seconds : 0.0) << " shots/s   ";
  std::cerr << line.str() << (done ? "\n" : "") << std::flush;
}

}  // namespace

void RadiosityCliOptions::add_to(CLI::App& app) {
  add_float(
      app, "--patch-size", solver.patch_size,
      "longest patch edge in world units (default: 1/12 of the scene's largest extent)",
      [](float x) { return std::isfinite(x) && x >= 0.0f; }, "a positive length in world units");
  add_double(
      app, "--tolerance", solver.tolerance, "stop when the unshot power is below this fraction of the emitted power",
      [](double x) { return x > 0.0 && x < 1.0; }, "a fraction in (0, 1)")
      ->capture_default_str();
  add_int(app, "--max-shots", solver.max_shots, "stop after this many shots", 0, std::numeric_limits<int>::max(),
          "0 or more (at most 2147483647)")
      ->capture_default_str();
  add_int(app, "--samples", solver.samples_per_side, "k: k x k sample points per patch for visibility and form factors",
          1, 16, "1 to 16")
      ->capture_default_str();
}

RadiosityOptions RadiosityCliOptions::options() const {
  RadiosityOptions o = solver;
  if (isatty(STDERR_FILENO)) {
    const double t = solver.tolerance;
    o.progress = [t](const RadiosityProgress& p) { draw_progress(p, t, p.finished); };
  }
  return o;
}

std::string radiosity_summary(const RadiositySolution& s) {
  std::ostringstream line;
  const auto exposed =
      std::count_if(s.patches.begin(), s.patches.end(), [](const Patch& p) { return p.exposed_area > 0.0f; });
  line << "radiosity: " << exposed << " patches (size " << s.patch_size << "), " << s.shots << " shots, unshot "
       << std::fixed << std::setprecision(2) << s.unshot_fraction * 100.0 << " % of emitted ("
       << (s.converged ? "converged" : "not converged") << "), " << s.rays << " rays in " << std::setprecision(2)
       << s.seconds << " s";
  return line.str();
}

}  // namespace irvol::cli
