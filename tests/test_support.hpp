// Helpers shared by the tests: every OpenCL device present, and paths to shared data.
#pragma once
#include <filesystem>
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

/// Runs the body once per device; skips with the reason when there is none.
#define IRVOL_FOR_EACH_DEVICE(dev)                                                                                     \
  if (::irvol::test::all_devices().empty()) GTEST_SKIP() << "no OpenCL device: " << ::irvol::test::no_device_reason(); \
  for (::irvol::Device & dev : ::irvol::test::all_devices())
