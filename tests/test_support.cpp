#include "test_support.hpp"

#include <sys/wait.h>

#include <unistd.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>

#include "irvol/error.hpp"

namespace irvol::test {
namespace {
struct Devices {
  std::vector<Device> devices;
  std::string reason;
  Devices() {
    try {
      for (const DeviceInfo& info : list_devices()) {
        devices.push_back(Device::open({info.platform_index, info.device_index}));
      }
      if (devices.empty()) reason = "the OpenCL platforms list no device";
    } catch (const Error& e) {
      reason = e.what();
    }
  }
};
Devices& devices() {
  static Devices d;
  return d;
}
}  // namespace

std::vector<Device>& all_devices() { return devices().devices; }
const std::string& no_device_reason() { return devices().reason; }
std::string shared_dir() { return IRVOL_SHARED_DIR; }

TempDir::TempDir(const std::string& name) {
  static std::atomic<int> counter{0};
  path_ = std::filesystem::temp_directory_path() /
          ("irvol-" + name + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  std::filesystem::remove_all(path_);
  std::filesystem::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

std::filesystem::path TempDir::write(const std::string& name, const std::string& bytes) const {
  const std::filesystem::path file = path_ / name;
  std::filesystem::create_directories(file.parent_path());
  std::ofstream out(file, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return file;
}

CommandResult run_command(const std::string& command, int timeout_seconds) {
  const std::string line = "timeout -k 5 " + std::to_string(timeout_seconds) + " " + command + " 2>&1";
  CommandResult result;
  FILE* pipe = ::popen(line.c_str(), "r");
  if (pipe == nullptr) return result;
  std::array<char, 4096> buffer{};
  std::size_t n = 0;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) result.output.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

}  // namespace irvol::test
