#include "test_support.hpp"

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

}  // namespace irvol::test
