#include "test_support.hpp"

#include <sys/wait.h>

#include <unistd.h>

#include <array>
#include <atomic>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <utility>

#include "irvol/error.hpp"

namespace irvol::test {
namespace {
#ifdef IRVOL_TEST_ENABLE_RUSTICL
// Mesa's rusticl lists its llvmpipe (CPU) device only when asked to: the tests run on it beside PoCL. A value
// the caller set (e.g. RUSTICL_ENABLE= to leave it out) is kept. Set before main, hence before the OpenCL
// loader reads it.
const bool rusticl_enabled = ::setenv("RUSTICL_ENABLE", "swrast", 0) == 0;
#endif

/// A short lower-case name for a platform: the usual names of the vendors' platforms, else its first word.
std::string platform_short_name(const std::string& platform) {
  const std::pair<const char*, const char*> known[] = {{"Portable Computing Language", "pocl"},
                                                       {"rusticl", "rusticl"},
                                                       {"Clover", "clover"},
                                                       {"NVIDIA", "nvidia"},
                                                       {"AMD", "amd"},
                                                       {"Intel", "intel"},
                                                       {"Apple", "apple"},
                                                       {"ARM", "arm"}};
  for (const auto& [part, name] : known) {
    if (platform.find(part) != std::string::npos) return name;
  }
  std::string name;
  for (const char c : platform) {
    if (std::isalnum(static_cast<unsigned char>(c)) == 0) break;
    name += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  return name.empty() ? "platform" : name;
}

std::string type_short_name(const std::string& type) {
  if (type == "GPU") return "gpu";
  if (type == "CPU") return "cpu";
  if (type == "accelerator") return "accelerator";
  return "device";
}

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

std::vector<DeviceCase> device_cases() {
  const std::vector<Device>& opened = all_devices();
  if (opened.empty()) return {DeviceCase{}};
  std::vector<DeviceCase> cases;
  for (std::size_t i = 0; i < opened.size(); ++i) {
    const DeviceInfo& info = opened[i].info();
    DeviceCase c;
    c.index = static_cast<int>(i);
    c.name =
        platform_short_name(info.platform_name) + "_" + type_short_name(info.type) + std::to_string(info.device_index);
    for (const DeviceCase& earlier : cases) {
      if (earlier.name == c.name) c.name += "_p" + std::to_string(info.platform_index);
    }
    cases.push_back(c);
  }
  return cases;
}

std::string device_case_name(const ::testing::TestParamInfo<DeviceCase>& info) { return info.param.name; }

void DeviceTest::SetUp() {
  if (GetParam().index < 0) GTEST_SKIP() << "no OpenCL device: " << no_device_reason();
  const DeviceInfo& info = device_under_test().info();
  trace_ = std::make_unique<::testing::ScopedTrace>(__FILE__, __LINE__,
                                                    "on " + GetParam().name + ": " + info.platform_name + " / " +
                                                        info.name + " (" + info.device_version + ", driver " +
                                                        info.driver_version + ")");
}

Device& DeviceTest::device_under_test() const { return all_devices().at(static_cast<std::size_t>(GetParam().index)); }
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
