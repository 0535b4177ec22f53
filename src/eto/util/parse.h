// Text to values for settings given on the command line, in recipes and from Python: one
// parser per kind, each error naming the setting and what it accepts.
#pragma once

#include <fmt/format.h>

#include <cmath>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

#include "eto/util/check.h"

namespace eto {

// A number of type T (integer or floating point); the whole text must be the number, and a
// floating-point value must be finite.
template <typename T>
T ParseNumber(const std::string& text, const std::string& what) {
  std::istringstream in(text);
  T v{};
  char rest = 0;
  const bool ok = static_cast<bool>(in >> v) && !(in >> rest);
  ETO_REQUIRE(ok, "{}: '{}' is not {}", what, text,
              std::is_integral_v<T> ? "an integer" : "a number");
  if constexpr (std::is_floating_point_v<T>)
    ETO_REQUIRE(std::isfinite(v), "{}: '{}' is not a finite number", what, text);
  return v;
}

// true / false, also as 1 / 0, on / off, yes / no.
inline bool ParseBool(const std::string& text, const std::string& what) {
  if (text == "1" || text == "true" || text == "on" || text == "yes") return true;
  if (text == "0" || text == "false" || text == "off" || text == "no") return false;
  throw InvalidInput(
      fmt::format("{}: '{}' is not a boolean; use true or false (1 or 0)", what, text));
}

// A comma-separated list of at least one name (empty items are skipped), e.g. "eto,sift".
inline std::vector<std::string> ParseNames(const std::string& text, const std::string& what) {
  std::vector<std::string> names;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) names.push_back(item);
  ETO_REQUIRE(!names.empty(), "{}: nothing named in '{}'", what, text);
  return names;
}

// A comma-separated list of at least one number, e.g. "1,0.5,2".
template <typename T>
std::vector<T> ParseList(const std::string& text, const std::string& what) {
  std::vector<T> values;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::stringstream one(item);
    T v{};
    char rest = 0;
    ETO_REQUIRE(static_cast<bool>(one >> v) && !(one >> rest),
                "{}: '{}' is not a comma-separated list of numbers (e.g. {})", what, text,
                std::is_integral_v<T> ? "0,90,-90" : "1,0.5,2");
    values.push_back(v);
  }
  ETO_REQUIRE(!values.empty(), "{}: give at least one value", what);
  return values;
}

}  // namespace eto
