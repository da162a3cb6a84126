// The irvol subcommands: each registers its options on the CLI11 app and returns the function that runs it.
#pragma once
#include <functional>

#include <CLI/CLI.hpp>

#include "irvol/device.hpp"

namespace irvol::cli {

/// --platform / --device, shared by every subcommand that opens a device (IRVOL_DEVICE=P.D otherwise).
struct DeviceFlags {
  int platform = -1;
  int device = -1;
  void add_to(CLI::App& app);
  /// The selection from the options, falling back to IRVOL_DEVICE.
  DeviceSelection selection() const;
  /// Opens the selected device with the options of the environment (host/env/environment.hpp).
  Device open() const;
};

/// Each returns the action to run when its subcommand is chosen; the action returns the exit code.
std::function<int()> add_devices_command(CLI::App& app);
std::function<int()> add_simulate_command(CLI::App& app);
std::function<int()> add_render_command(CLI::App& app);
std::function<int()> add_view_command(CLI::App& app);
std::function<int()> add_radiosity_command(CLI::App& app);
std::function<int()> add_compare_command(CLI::App& app);
std::function<int()> add_pathtrace_command(CLI::App& app);

}  // namespace irvol::cli
