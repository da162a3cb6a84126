#include <algorithm>
#include <cstdlib>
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

/// The diffusion kernel's shape on the device under `options` (IRVOL_UPDATE_SHAPE, IRVOL_LIGHT_READS).
std::string shape_of(const DeviceInfo& d, const DeviceOptions& options) {
  const std::string width = " (preferred float vector width " + std::to_string(d.preferred_float_vector_width) + ")";
  if (chosen_update_shape(d, options) == UpdateShape::Runs) return "runs of 4 cells per work-item" + width;
  return std::string("one cell per work-item") +
         (prefers_light_images(d, options) ? ", light read through images" : "") + width;
}
}  // namespace

std::function<int()> add_devices_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("devices", "list OpenCL platforms and devices");
  (void)cmd;
  return [] {
    const DeviceOptions options = env::device_options();  // a bad IRVOL_* value fails before any output
    const std::vector<DeviceInfo> devices = list_devices();
    // What a command without --platform/--device opens: IRVOL_DEVICE's choice, else the library's default.
    const DeviceSelection from_environment = env::device_selection();
    const DeviceSelection chosen =
        from_environment.platform >= 0
            ? DeviceSelection{from_environment.platform, std::max(from_environment.device, 0)}
            : default_device();
    const char* why = from_environment.platform >= 0 ? " (IRVOL_DEVICE's choice)" : " (the default)";
    int last_platform = -1;
    for (const DeviceInfo& d : devices) {
      if (d.platform_index != last_platform) {
        std::cout << "platform " << d.platform_index << ": " << d.platform_name << " (" << d.platform_version << ")\n";
        last_platform = d.platform_index;
      }
      const bool is_chosen = d.platform_index == chosen.platform && d.device_index == chosen.device;
      std::cout << "  device " << d.platform_index << "." << d.device_index << ": " << d.name << (is_chosen ? why : "")
                << "\n"
                << "    type " << d.type << ", " << d.compute_units << " compute units, global memory "
                << mib(d.global_mem_bytes) << ", max allocation " << mib(d.max_alloc_bytes) << "\n"
                << "    " << d.device_version << ", " << d.opencl_c_version << ", driver " << d.driver_version << "\n"
                << "    cl_khr_gl_sharing " << yes_no(d.gl_sharing) << ", cl_khr_fp16 " << yes_no(d.fp16)
                << ", 3D image writes " << yes_no(d.image3d_writes) << "\n"
                << "    diffusion kernel: " << shape_of(d, options) << "\n";
    }
    if (devices.empty()) std::cout << "no OpenCL devices\n";
    if (std::none_of(devices.begin(), devices.end(),
                     [](const DeviceInfo& d) { return d.platform_name == "rusticl"; }) &&
        std::getenv("RUSTICL_ENABLE") == nullptr) {
      std::cout << "(Mesa's rusticl, where installed, lists its CPU device llvmpipe only with RUSTICL_ENABLE=swrast)\n";
    }
    return 0;
  };
}

}  // namespace irvol::cli
