#include "environment.hpp"

#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "irvol/error.hpp"

namespace irvol::env {

namespace {

/// The variable's value, or empty when it is unset.
std::string variable(const char* name) {
  const char* value = std::getenv(name);
  return value == nullptr ? std::string() : std::string(value);
}

int parse_index(const std::string& text, const std::string& what) {
  std::size_t used = 0;
  int value = -1;
  try {
    value = std::stoi(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || value < 0) {
    throw UsageError(what + ": expected a non-negative integer, got '" + text + "'");
  }
  return value;
}

/// The value the variable `name` names among `values`, `fallback` when unset or empty; UsageError naming the
/// variable, its value and `expected` otherwise.
template <class T>
T choice(const char* name, T fallback, const std::vector<std::pair<std::string, T>>& values, const char* expected) {
  const std::string text = variable(name);
  if (text.empty()) return fallback;
  for (const auto& [word, value] : values) {
    if (word == text) return value;
  }
  throw UsageError(std::string(name) + " '" + text + "': expected " + expected);
}

}  // namespace

DeviceSelection device_selection() {
  DeviceSelection selection;
  const std::string text = variable("IRVOL_DEVICE");
  if (text.empty()) return selection;
  const auto dot = text.find('.');
  selection.platform = parse_index(text.substr(0, dot), "IRVOL_DEVICE platform (expected P.D)");
  if (dot != std::string::npos)
    selection.device = parse_index(text.substr(dot + 1), "IRVOL_DEVICE device (expected P.D)");
  return selection;
}

std::string shader_dir() { return variable("IRVOL_SHADER_DIR"); }

DeviceOptions device_options() {
  DeviceOptions options;
  if (const char* slabs = std::getenv("IRVOL_CORE_SLABS"); slabs != nullptr) {
    const std::string text(slabs);
    if (text == "0") {
      options.core_slabs = CoreSlabs::Off;
    } else if (text == "1") {
      options.core_slabs = CoreSlabs::Auto;
    } else if (text == "force") {
      options.core_slabs = CoreSlabs::Force;
    } else {
      throw UsageError("IRVOL_CORE_SLABS '" + text + "': expected 0 (off), 1 (where it pays, the default) or force");
    }
  }
  options.huge_pages = variable("IRVOL_HUGE_PAGES") != "0";
  if (const std::string group = variable("IRVOL_WORK_GROUP"); !group.empty()) {
    const auto comma = group.find(',');
    if (comma == std::string::npos) throw UsageError("IRVOL_WORK_GROUP '" + group + "': expected X,Y");
    options.work_group_x = parse_index(group.substr(0, comma), "IRVOL_WORK_GROUP x (expected X,Y)");
    options.work_group_y = parse_index(group.substr(comma + 1), "IRVOL_WORK_GROUP y (expected X,Y)");
    if (options.work_group_x == 0 || options.work_group_y == 0) {
      throw UsageError("IRVOL_WORK_GROUP '" + group + "': expected two positive sizes X,Y");
    }
  }
  options.update_shape =
      choice<UpdateShape>("IRVOL_UPDATE_SHAPE", options.update_shape,
                          {{"auto", UpdateShape::Auto}, {"runs", UpdateShape::Runs}, {"cells", UpdateShape::Cells}},
                          "auto (per device, the default), runs (4 cells per work-item) or cells (one)");
  options.light_reads =
      choice<LightReads>("IRVOL_LIGHT_READS", options.light_reads,
                         {{"auto", LightReads::Auto}, {"buffer", LightReads::Buffer}, {"image", LightReads::Image}},
                         "auto (per device, the default), buffer or image");
  options.kernel_dir = variable("IRVOL_KERNEL_DIR");
  if (const std::string fault = variable("IRVOL_INJECT_FAULT"); !fault.empty()) {
    // "alloc:N[:CODE]" or "enqueue:N[:CODE]", CODE an OpenCL error code such as -5.
    const auto first = fault.find(':');
    const std::string kind = fault.substr(0, first);
    if (first == std::string::npos || (kind != "alloc" && kind != "enqueue")) {
      throw UsageError("IRVOL_INJECT_FAULT '" + fault + "': expected alloc:N[:CODE] or enqueue:N[:CODE]");
    }
    const auto second = fault.find(':', first + 1);
    options.fault.calls_before =
        parse_index(fault.substr(first + 1, second == std::string::npos ? std::string::npos : second - first - 1),
                    "IRVOL_INJECT_FAULT count");
    const bool allocation = kind == "alloc";
    options.fault.point = allocation ? FaultInjection::Point::Allocation : FaultInjection::Point::Enqueue;
    options.fault.code = allocation ? -4 /* CL_MEM_OBJECT_ALLOCATION_FAILURE */ : -5 /* CL_OUT_OF_RESOURCES */;
    if (second != std::string::npos) {
      const std::string code = fault.substr(second + 1);
      const bool negative = !code.empty() && code[0] == '-';
      options.fault.code = parse_index(negative ? code.substr(1) : code, "IRVOL_INJECT_FAULT code");
      if (negative) options.fault.code = -options.fault.code;
    }
  }
  return options;
}

}  // namespace irvol::env
