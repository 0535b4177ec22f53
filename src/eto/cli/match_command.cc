// eto match IMG0 IMG1 [--method NAME] [--out FILE.json|FILE.txt] [--viz FILE.png]
#include <fmt/format.h>

#include <memory>

#include "eto/cli/commands.h"
#include "eto/image/image.h"
#include "eto/io/image_io.h"
#include "eto/io/matches_io.h"
#include "eto/io/visualize.h"
#include "eto/matching/factory.h"
#include "eto/util/timer.h"

namespace eto::cli {

namespace {

struct MatchArgs {
  std::string image0, image1, out, viz;
  MatcherFlags matcher;
};

void RunMatch(const MatchArgs& args) {
  const MatcherOptions options = MatcherFromFlags(args.matcher);
  if (!args.out.empty()) CheckMatchesPath(args.out);
  const cv::Mat image0 = LoadImage(args.image0);
  const cv::Mat image1 = LoadImage(args.image1);
  auto matcher = CreateMatcher(options);
  Timer timer;
  const Matches matches = matcher->Match(image0, image1);
  const double ms = timer.ElapsedMs();
  if (!args.out.empty()) {
    WriteMatches(
        args.out, matches,
        MatchInfo{args.image0, args.image1, matcher->Name(), image0.size(), image1.size(), ms});
  }
  if (!args.viz.empty()) SaveImage(args.viz, DrawMatches(image0, image1, matches));
  // The sizes matched at, when --resize changed them (the matches are in the originals' pixels).
  const cv::Size s0 = ResizedSize(image0.size(), options.resize),
                 s1 = ResizedSize(image1.size(), options.resize);
  const std::string resized =
      s0 == image0.size() && s1 == image1.size()
          ? ""
          : fmt::format(", matched at {}x{} and {}x{}", s0.width, s0.height, s1.width, s1.height);
  fmt::print("{} matches ({} on {}x{} and {}x{}{}) in {:.1f} ms{}{}\n", matches.size(),
             matcher->Name(), image0.cols, image0.rows, image1.cols, image1.rows, resized, ms,
             args.out.empty() ? "" : ", written to " + args.out,
             args.viz.empty() ? "" : ", picture in " + args.viz);
}

}  // namespace

void AddMatchCommand(CLI::App& app) {
  auto args = std::make_shared<MatchArgs>();
  args->matcher.resize = MatcherOptions{}.resize.ToString();
  CLI::App* cmd = app.add_subcommand("match", "Match two images");
  cmd->add_option("image0", args->image0, "first image")->required();
  cmd->add_option("image1", args->image1, "second image")->required();
  AddMatcherFlags(cmd, args->matcher, "matching method");
  AddResizeFlag(cmd, args->matcher);
  cmd->add_option("--out,-o", args->out,
                  "write matches: .json (with metadata) or .txt (x0 y0 x1 y1 confidence per line)");
  cmd->add_option("--viz", args->viz, "write a picture of the matches (e.g. matches.png)");
  cmd->callback([args] { RunMatch(*args); });
}

}  // namespace eto::cli
