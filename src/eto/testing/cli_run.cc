#include "eto/testing/cli_run.h"

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>

#include "eto/testing/scratch.h"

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

CliRun RunEtoMeasured(const std::string& args, const std::string& env) {
  CliRun r;
  const std::string log = ScratchDir() + "/output.txt";
  // `exec` makes the measured process eto itself, not the shell.
  const std::string cmd =
      "exec env " + env + " " + ETO_CLI_PATH + " " + args + " > " + log + " 2>&1";
  const pid_t pid = ::fork();
  if (pid < 0) return r;
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  int raw = 0;
  struct rusage usage {};
  if (::wait4(pid, &raw, 0, &usage) != pid) return r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
  r.peak_rss_kb = usage.ru_maxrss;
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  r.output = ss.str();
  return r;
}

CliRun RunEto(const std::string& args) { return RunShell(std::string(ETO_CLI_PATH) + " " + args); }

}  // namespace eto::testing
