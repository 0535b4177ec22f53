// eto: fast two-view local feature matching. One binary, many subcommands.
#include <fmt/format.h>

#include <cstdio>
#include <exception>

#include "eto/cli/commands.h"
#include "eto/util/check.h"
#include "eto/util/runtime.h"

int main(int argc, char** argv) {
  CLI::App app{"eto: fast, accurate two-view local feature matching"};
  app.require_subcommand(1);
  int threads = 0;
  app.add_option("--threads", threads,
                 "CPU threads, at most the cores available (0: one per core); before or after "
                 "the command")
      ->check(CLI::Range(0, 1 << 20));
  bool fixed_threads = false;
  app.add_flag("--fixed-threads", fixed_threads,
               "keep --threads' count while other processes keep cores busy (default: eto uses "
               "fewer then, re-deciding before each pair)");
  // Options of the program (--threads) may also follow the command's name.
  app.fallthrough();
  app.parse_complete_callback([&] {
    const int cores = eto::AvailableCores();
    if (threads > cores) {
      std::fprintf(stderr, "eto: --threads %d is more than the %d cores available: using %d\n",
                   threads, cores, cores);
      threads = cores;
    }
    eto::InitRuntime(threads);
    eto::SetThreadAdaptation(!fixed_threads);
  });
#ifdef ETO_WITH_OPENCV
  eto::cli::AddMatchCommand(app);
  eto::cli::AddEvalCommand(app);
  eto::cli::AddMethodsCommand(app);
  eto::cli::AddMatchPairsCommand(app);
  eto::cli::AddPlotCommand(app);
  eto::cli::AddPackPhotosCommand(app);
  eto::cli::AddSamplePairsCommand(app);
  eto::cli::AddRenderRoomsCommand(app);
#endif
  eto::cli::AddModelCommand(app);
  eto::cli::AddBenchCommand(app);
  eto::cli::AddTrainCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  } catch (const eto::InvalidInput& e) {
    std::fprintf(stderr, "eto: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "eto: internal error: %s\n", e.what());
    return 1;
  }
  return 0;
}
