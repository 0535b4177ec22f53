// Error types of eto, part of its public API (every public header that can throw brings it).
//
// Two kinds of failure:
//  * InvalidInput: the user gave something eto cannot use (a missing file, a malformed pair
//    line, a bad option). The message says what was wrong and what to do; the CLI prints it
//    and exits with status 2.
//  * Error: anything else eto cannot recover from (an internal contract violation).
#pragma once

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
