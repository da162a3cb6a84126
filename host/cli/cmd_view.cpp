// irvol view: placeholder until the viewer lands.
#include "commands.hpp"
#include "irvol/error.hpp"

namespace irvol::cli {
std::function<int()> add_view_command(CLI::App& app) {
  app.add_subcommand("view", "interactive viewer (not yet)");
  return []() -> int { throw UsageError("view: not implemented yet"); };
}
}  // namespace irvol::cli
