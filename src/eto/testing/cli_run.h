// Running the `eto` binary from tests.
#pragma once

#include <string>

namespace eto::testing {

struct CliRun {
  int status = -1;     // exit status (128 + signal when killed)
  std::string output;  // stdout and stderr together
};

// Runs `eto ARGS` (the binary this test build made) and waits for it.
CliRun RunEto(const std::string& args);

// Runs a shell command line and waits for it.
CliRun RunShell(const std::string& command);

}  // namespace eto::testing
