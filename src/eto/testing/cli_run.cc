#include "eto/testing/cli_run.h"

#include <sys/wait.h>

#include <cstdio>

namespace eto::testing {

CliRun RunShell(const std::string& command) {
  CliRun r;
  const std::string cmd = command + " 2>&1";
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) r.output.append(buf, n);
  const int raw = ::pclose(pipe);
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
  return r;
}

CliRun RunEto(const std::string& args) { return RunShell(std::string(ETO_CLI_PATH) + " " + args); }

}  // namespace eto::testing
