// Typed command-line options: every value is converted and checked once, while CLI11 parses, into a typed
// field, so that nothing after parsing reads option text again. A refusal is a CLI::ValidationError whose
// message names the option, the value given and what was expected; main prints it on one line, status 1.
#pragma once
#include <functional>
#include <initializer_list>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "irvol/error.hpp"

namespace irvol::cli {

/// A value as --help shows it: what streaming it writes, as CLI11 does for its own defaults (nothing for a
/// type that cannot be streamed).
template <class T>
std::string default_text(const T& value) {
  if constexpr (CLI::detail::is_ostreamable<T>::value) {
    std::ostringstream out;
    out << value;
    return out.str();
  } else {
    return std::string();
  }
}

/// Adds NAME (given at most once): its text is handed, when parsed, to `apply`, which stores what it means and
/// throws UsageError, with the whole message, for text it refuses.
CLI::Option* add_parsed(CLI::App& app, const std::string& name, const std::string& help,
                        std::function<void(const std::string&)> apply, const std::string& type_name);

/// Adds NAME (given at most once): its text is converted when parsed by `convert`, which throws UsageError,
/// with the whole message, for text it refuses. capture_default_str() shows `target`'s value as the default.
template <class T>
CLI::Option* add_converted(CLI::App& app, const std::string& name, T& target, const std::string& help,
                           std::function<T(const std::string&)> convert, const std::string& type_name) {
  CLI::Option* option = add_parsed(
      app, name, help, [&target, convert](const std::string& text) { target = convert(text); }, type_name);
  return option->default_function([&target] { return default_text(target); });
}

/// Adds NAME, repeatable: each text given is converted when parsed by convert(text, index), index counting
/// from 0 in the order given, and `target` holds the values in that order.
template <class T>
CLI::Option* add_converted_list(CLI::App& app, const std::string& name, std::vector<T>& target, const std::string& help,
                                std::function<T(const std::string&, std::size_t)> convert,
                                const std::string& type_name) {
  auto callback = [&target, convert](const CLI::results_t& results) {
    std::vector<T> values;
    try {
      for (const std::string& text : results) values.push_back(convert(text, values.size()));
    } catch (const UsageError& e) {
      throw CLI::ValidationError(e.what());
    }
    target = std::move(values);
    return true;
  };
  CLI::Option* option = app.add_option(name, CLI::callback_t(callback), help);
  // As CLI11 sets up a std::vector<std::string> option: one text per value, any number of values.
  return option->type_name(type_name)->type_size(1)->expected(CLI::detail::expected_max_vector_size);
}

/// A whole number from lo to hi (CLI11's integer syntax): other text, or a number out of range, is refused as
/// "NAME TEXT: expected EXPECTED".
CLI::Option* add_int(CLI::App& app, const std::string& name, int& target, const std::string& help, int lo, int hi,
                     const std::string& expected);

/// A number (CLI11's syntax, which takes inf and nan) that `accept` takes: other text, or a value `accept`
/// refuses, is refused as "NAME TEXT: expected EXPECTED".
CLI::Option* add_float(CLI::App& app, const std::string& name, float& target, const std::string& help,
                       std::function<bool(float)> accept, const std::string& expected);
CLI::Option* add_double(CLI::App& app, const std::string& name, double& target, const std::string& help,
                        std::function<bool(double)> accept, const std::string& expected);

/// Splits "a,b,c" into exactly `count` finite numbers; throws UsageError naming the option, the text and
/// `expected` otherwise.
std::vector<double> parse_numbers(const std::string& text, std::size_t count, const std::string& option,
                                  const std::string& expected);

/// "a", "a or b", "a, b or c".
std::string or_list(const std::vector<std::string>& words);

/// The names of an enumeration's values, each from its to_string() (found by argument-dependent lookup).
template <class E>
std::vector<std::pair<std::string, E>> names_of(std::initializer_list<E> values) {
  std::vector<std::pair<std::string, E>> names;
  for (E value : values) names.emplace_back(to_string(value), value);
  return names;
}

/// Text to an enumeration value through CLI::CheckedTransformer; text that names no value (the values'
/// numbers included, which CheckedTransformer alone would take) is refused as
/// "unknown WHAT 'TEXT': expected A, B or C" (CLI11 puts "NAME: " in front).
template <class E>
CLI::Validator named_values(const std::vector<std::pair<std::string, E>>& names, const std::string& what) {
  std::vector<std::string> words;
  for (const auto& name : names) words.push_back(name.first);
  const CLI::CheckedTransformer to_value(names);
  const std::string expected = or_list(words);
  return CLI::Validator(
      [to_value, words, what, expected](std::string& text) {
        for (const std::string& word : words) {
          if (word == text) return to_value(text);
        }
        return "unknown " + what + " '" + text + "': expected " + expected;
      },
      "{" + CLI::detail::join(words, ",") + "}");
}

/// Adds NAME, one of `names` (named_values), into `target`; --help shows the names and the default.
template <class E>
CLI::Option* add_enum(CLI::App& app, const std::string& name, E& target, const std::string& help,
                      const std::vector<std::pair<std::string, E>>& names, const std::string& what) {
  std::string default_name;
  for (const auto& n : names) {
    if (n.second == target) default_name = n.first;
  }
  return app.add_option(name, target, help)
      ->type_name("TEXT")
      ->transform(named_values(names, what))
      ->default_str(default_name);
}

}  // namespace irvol::cli
