// Contract checks used across eto (the error types are in eto/util/error.h).
#pragma once

#include <fmt/format.h>

#include "eto/util/error.h"

// ETO_CHECK(cond, "fmt {}", args...): throws eto::Error with file:line when cond is false.
#define ETO_CHECK(cond, ...)                                                                    \
  do {                                                                                          \
    if (!(cond)) {                                                                              \
      throw ::eto::Error(fmt::format("{}:{}: check '{}' failed: {}", __FILE__, __LINE__, #cond, \
                                     fmt::format(__VA_ARGS__)));                                \
    }                                                                                           \
  } while (0)

// ETO_REQUIRE(cond, "fmt {}", args...): throws eto::InvalidInput (user-facing message).
#define ETO_REQUIRE(cond, ...)                                        \
  do {                                                                \
    if (!(cond)) throw ::eto::InvalidInput(fmt::format(__VA_ARGS__)); \
  } while (0)
