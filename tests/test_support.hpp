// Helpers shared by the tests: every OpenCL device present, and paths to shared data.
#pragma once
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "irvol/device.hpp"

namespace irvol::test {

/// Every device of every platform, opened. Empty when no platform is installed (tests then skip, saying so).
std::vector<Device>& all_devices();

/// Why all_devices() is empty (the error text), or "" when devices exist.
const std::string& no_device_reason();

/// One OpenCL device as a test case: its index in all_devices() and the name CTest lists it by,
/// "PLATFORM_TYPEn" (e.g. "pocl_cpu0", "rusticl_cpu0", "nvidia_gpu0": platform, device type, index within the
/// platform). Without any device, the one case "no_device" (index -1) skips, saying why.
struct DeviceCase {
  int index = -1;
  std::string name = "no_device";
};

/// GoogleTest prints a case by its name.
inline void PrintTo(const DeviceCase& c, std::ostream* out) { *out << c.name; }

/// Every device present as a test case, in the order of all_devices(), or the one no_device case.
std::vector<DeviceCase> device_cases();

/// The test fixture of a suite that runs once per device: TEST_P(Suite, Case) { Device& d = device_under_test(); }
/// after IRVOL_DEVICE_TEST_SUITE(Suite). Every failure message names the device (a scoped trace).
class DeviceTest : public ::testing::TestWithParam<DeviceCase> {
 protected:
  void SetUp() override;
  Device& device_under_test() const;

 private:
  std::unique_ptr<::testing::ScopedTrace> trace_;
};

std::string device_case_name(const ::testing::TestParamInfo<DeviceCase>& info);

/// ../shared relative to the source tree.
std::string shared_dir();

/// A fresh directory under the system's temporary directory, removed with everything in it on destruction.
class TempDir {
 public:
  /// `name` becomes part of the directory's name, which is unique per process and call.
  explicit TempDir(const std::string& name = "test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  /// Writes `bytes` to `name` inside the directory (creating subdirectories) and returns the full path.
  std::filesystem::path write(const std::string& name, const std::string& bytes) const;

 private:
  std::filesystem::path path_;
};

/// What a command printed (stdout and stderr together) and its exit code (128 + signal when killed).
struct CommandResult {
  int exit_code = -1;
  std::string output;
  bool timed_out() const { return exit_code == 124 || exit_code == 137; }
};

/// Runs `command` through the shell under `timeout` (killed 5 s after it), capturing stdout and stderr.
CommandResult run_command(const std::string& command, int timeout_seconds = 300);

}  // namespace irvol::test

/// Declares the fixture of a suite whose cases run once per device (DeviceTest) and instantiates it for every
/// device: CTest lists "EXECUTABLE.Suite.Case/pocl_cpu0", "EXECUTABLE.Suite.Case/rusticl_cpu0", ...
#define IRVOL_DEVICE_TEST_SUITE(Suite)               \
  class Suite : public ::irvol::test::DeviceTest {}; \
  INSTANTIATE_TEST_SUITE_P(, Suite, ::testing::ValuesIn(::irvol::test::device_cases()), ::irvol::test::device_case_name)
