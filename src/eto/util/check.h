// Error types and contract checks used across eto.
//
// Two kinds of failure:
//  * InvalidInput: the user gave something eto cannot use (a missing file, a malformed pair
//    line, a bad option). The message says what was wrong and what to do; the CLI prints it
//    and exits with status 2.
//  * Error: anything else eto cannot recover from (an internal contract violation).
#pragma once

#include <fmt/format.h>

#include <stdexcept>
#include <string>

namespace eto {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class InvalidInput : public Error {
 public:
  using Error::Error;
};

}  // namespace eto

// ETO_CHECK(cond, "fmt {}", args...): throws eto::Error with file:line when cond is false.
#define ETO_CHECK(cond, ...)                                                          \
  do {                                                                                \
    if (!(cond)) {                                                                    \
      throw ::eto::Error(fmt::format("{}:{}: check '{}' failed: {}", __FILE__, __LINE__, \
                                     #cond, fmt::format(__VA_ARGS__)));               \
    }                                                                                 \
  } while (0)

// ETO_REQUIRE(cond, "fmt {}", args...): throws eto::InvalidInput (user-facing message).
#define ETO_REQUIRE(cond, ...)                                     \
  do {                                                             \
    if (!(cond)) throw ::eto::InvalidInput(fmt::format(__VA_ARGS__)); \
  } while (0)
