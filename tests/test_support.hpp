// Helpers shared by the tests: every OpenCL device present, and paths to shared data.
#pragma once
#include <string>
#include <vector>

#include "irvol/device.hpp"

namespace irvol::test {

/// Every device of every platform, opened. Empty when no platform is installed (tests then skip, saying so).
std::vector<Device>& all_devices();

/// Why all_devices() is empty (the error text), or "" when devices exist.
const std::string& no_device_reason();

/// ../shared relative to the source tree.
std::string shared_dir();

}  // namespace irvol::test

/// Runs the body once per device; skips with the reason when there is none.
#define IRVOL_FOR_EACH_DEVICE(dev)                                                        \
  if (::irvol::test::all_devices().empty())                                              \
    GTEST_SKIP() << "no OpenCL device: " << ::irvol::test::no_device_reason();           \
  for (::irvol::Device & dev : ::irvol::test::all_devices())
