#include "typed_options.hpp"

#include <cctype>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

namespace irvol::cli {

namespace {

/// Converts with CLI11's own conversion (what a plain add_option of T would accept), then asks `accept`.
template <class T>
CLI::Option* add_checked(CLI::App& app, const std::string& name, T& target, const std::string& help,
                         std::function<bool(T)> accept, const std::string& expected, const std::string& type_name) {
  const std::function<T(const std::string&)> convert = [name, accept, expected](const std::string& text) {
    T value{};
    if (!CLI::detail::lexical_cast(text, value) || !accept(value)) {
      throw UsageError(name + " " + text + ": expected " + expected);
    }
    return value;
  };
  return add_converted(app, name, target, help, convert, type_name);
}

}  // namespace

CLI::Option* add_parsed(CLI::App& app, const std::string& name, const std::string& help,
                        std::function<void(const std::string&)> apply, const std::string& type_name) {
  auto callback = [apply](const CLI::results_t& results) {
    try {
      apply(results.back());
    } catch (const UsageError& e) {
      throw CLI::ValidationError(e.what());
    }
    return true;
  };
  return app.add_option(name, CLI::callback_t(callback), help)->type_name(type_name);
}

CLI::Option* add_int(CLI::App& app, const std::string& name, int& target, const std::string& help, int lo, int hi,
                     const std::string& expected) {
  return add_checked<int>(
      app, name, target, help, [lo, hi](int v) { return v >= lo && v <= hi; }, expected, "INT");
}

CLI::Option* add_float(CLI::App& app, const std::string& name, float& target, const std::string& help,
                       std::function<bool(float)> accept, const std::string& expected) {
  return add_checked<float>(app, name, target, help, std::move(accept), expected, "FLOAT");
}

CLI::Option* add_double(CLI::App& app, const std::string& name, double& target, const std::string& help,
                        std::function<bool(double)> accept, const std::string& expected) {
  return add_checked<double>(app, name, target, help, std::move(accept), expected, "FLOAT");
}

std::string or_list(const std::vector<std::string>& words) {
  std::string list;
  for (std::size_t i = 0; i < words.size(); ++i) {
    if (i > 0) list += i + 1 == words.size() ? " or " : ", ";
    list += words[i];
  }
  return list;
}

std::vector<double> parse_numbers(const std::string& text, std::size_t count, const std::string& option,
                                  const std::string& expected) {
  std::vector<double> values;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    std::size_t used = 0;
    double v = 0.0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    while (used < item.size() && std::isspace(static_cast<unsigned char>(item[used]))) ++used;
    if (item.empty() || used != item.size() || !std::isfinite(v)) {
      throw UsageError(option + " '" + text + "': '" + item + "' is not a finite number; expected " + expected);
    }
    values.push_back(v);
  }
  if (values.size() != count || (!text.empty() && text.back() == ',')) {
    throw UsageError(option + " '" + text + "': expected " + expected);
  }
  return values;
}

}  // namespace irvol::cli
