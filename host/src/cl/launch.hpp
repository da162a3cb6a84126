// What every launch of the library's kernels shares: global sizes rounded up to a multiple of the work-group size
// (PoCL has no non-uniform work-groups; the kernels guard), and the device time of launches from their profiling
// events (the device's queue and its core queues profile).
#pragma once
#include <algorithm>
#include <cstddef>
#include <limits>
#include <vector>

#include "cl/opencl.hpp"

namespace irvol {

/// n rounded up to a multiple of `multiple` (> 0).
inline std::size_t round_up(std::size_t n, std::size_t multiple) { return (n + multiple - 1) / multiple * multiple; }

/// Device seconds of one launch, from its event's profiling times: end - start, 0 where the device gives none
/// (or gives them out of order).
inline double event_seconds(const cl::Event& e) {
  const cl_ulong start = e.getProfilingInfo<CL_PROFILING_COMMAND_START>();
  const cl_ulong end = e.getProfilingInfo<CL_PROFILING_COMMAND_END>();
  return end > start ? static_cast<double>(end - start) * 1e-9 : 0.0;
}

/// Device seconds of launches that ran side by side: from the earliest start to the latest end of their events,
/// 0 where there are none or the device gives no profiling times.
inline double span_seconds(const std::vector<cl::Event>& events) {
  cl_ulong first_start = std::numeric_limits<cl_ulong>::max();
  cl_ulong last_end = 0;
  for (const cl::Event& e : events) {
    first_start = std::min(first_start, e.getProfilingInfo<CL_PROFILING_COMMAND_START>());
    last_end = std::max(last_end, e.getProfilingInfo<CL_PROFILING_COMMAND_END>());
  }
  return last_end > first_start ? static_cast<double>(last_end - first_start) * 1e-9 : 0.0;
}

}  // namespace irvol
