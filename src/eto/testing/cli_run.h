// Running the `eto` binary from tests.
#pragma once

#include <string>

namespace eto::testing {

struct CliRun {
  int status = -1;       // exit status (128 + signal when killed)
  std::string output;    // stdout and stderr together
  long peak_rss_kb = 0;  // the process's peak resident memory (RunEtoMeasured only)
};

// Runs `eto ARGS` (the binary this test build made) and waits for it.
CliRun RunEto(const std::string& args);

// Like RunEto, and measures the process's peak resident memory. `env` (e.g. "A=1 B=2") is
// prepended to the command.
CliRun RunEtoMeasured(const std::string& args, const std::string& env = "");

// Runs a shell command line and waits for it.
CliRun RunShell(const std::string& command);

}  // namespace eto::testing
