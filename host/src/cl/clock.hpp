// Wall-clock seconds for the library's timings (trace, bounce, set-up times in its reports): header-only and free
// of OpenCL, so that every part of the library times itself the same way.
#pragma once
#include <chrono>

namespace irvol {

/// Wall-clock seconds from `start` to now, on the steady clock.
inline double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace irvol
