#include <iomanip>
#include <iostream>

#include "commands.hpp"
#include "environment.hpp"
#include "irvol/error.hpp"

namespace irvol::cli {

void DeviceFlags::add_to(CLI::App& app) {
  app.add_option("--platform", platform, "OpenCL platform index (see `irvol devices`)")->check(CLI::NonNegativeNumber);
  app.add_option("--device", device, "device index within the platform")->check(CLI::NonNegativeNumber);
}

DeviceSelection DeviceFlags::selection() const {
  if (platform >= 0 || device >= 0) return {platform, device};
  return env::device_selection();
}

Device DeviceFlags::open() const { return Device::open(selection(), env::device_options()); }

namespace {
std::string mib(std::uint64_t bytes) {
  std::ostringstream out;
  out << bytes / (1024 * 1024) << " MiB";
  return out.str();
}
const char* yes_no(bool b) { return b ? "yes" : "no"; }
}  // namespace

std::function<int()> add_devices_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("devices", "list OpenCL platforms and devices");
  (void)cmd;
  return [] {
    const std::vector<DeviceInfo> devices = list_devices();
    int last_platform = -1;
    for (const DeviceInfo& d : devices) {
      if (d.platform_index != last_platform) {
        std::cout << "platform " << d.platform_index << ": " << d.platform_name << " (" << d.platform_version << ")\n";
        last_platform = d.platform_index;
      }
      std::cout << "  device " << d.platform_index << "." << d.device_index << ": " << d.name << "\n"
                << "    type " << d.type << ", " << d.compute_units << " compute units, global memory "
                << mib(d.global_mem_bytes) << ", max allocation " << mib(d.max_alloc_bytes) << "\n"
                << "    " << d.device_version << ", " << d.opencl_c_version << ", driver " << d.driver_version << "\n"
                << "    cl_khr_gl_sharing " << yes_no(d.gl_sharing) << ", cl_khr_fp16 " << yes_no(d.fp16)
                << ", 3D image writes " << yes_no(d.image3d_writes) << "\n";
    }
    if (devices.empty()) std::cout << "no OpenCL devices\n";
    return 0;
  };
}

}  // namespace irvol::cli
