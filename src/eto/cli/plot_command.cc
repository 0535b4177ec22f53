// eto plot-log LOG.jsonl --out FILE.png: training loss and validation metrics of a run.
#include <fmt/format.h>

#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "eto/cli/commands.h"
#include "eto/io/image_io.h"
#include "eto/io/plot.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::cli {

namespace {

void RunPlotLog(const std::string& log_path, const std::string& out) {
  std::istringstream in(ReadFile(log_path, "training log"));
  Series loss{"loss", {}, {}}, exact{"cell exact", {}, {}}, near{"cell within 1", {}, {}};
  Series c3{"corner acc <3px", {}, {}}, c5{"corner acc <5px", {}, {}}, pt{"point acc <1px", {}, {}};
  // The fine stage logs its own batch metrics instead of the coarse cell accuracy.
  Series pick{"segmentation pick ok", {}, {}}, window{"truth in refine window", {}, {}};
  Series mid{"truth in middle window", {}, {}};  // full-m2: the M2 window (+-24 px)
  std::string line;
  int rows = 0;
  while (std::getline(in, line)) {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::exception&) {
      continue;
    }
    const double step = j.value("step", 0);
    if (j.contains("loss")) {
      loss.x.push_back(step);
      loss.y.push_back(j["loss"].get<double>());
      const auto& m = j.value("metrics", nlohmann::json::object());
      if (m.contains("cell_exact")) {
        exact.x.push_back(step);
        exact.y.push_back(100 * m["cell_exact"].get<double>());
        near.x.push_back(step);
        near.y.push_back(100 * m["cell_near"].get<double>());
      }
      if (m.contains("seg_pick_ok")) {
        pick.x.push_back(step);
        pick.y.push_back(100 * m["seg_pick_ok"].get<double>());
      }
      if (m.contains("fine_in_window")) {
        window.x.push_back(step);
        window.y.push_back(100 * m["fine_in_window"].get<double>());
      }
      if (m.contains("mid_fine_in_window")) {
        mid.x.push_back(step);
        mid.y.push_back(100 * m["mid_fine_in_window"].get<double>());
      }
      ++rows;
    }
    if (j.contains("validation")) {
      const auto& v = j["validation"];
      for (auto* s : {&c3, &c5, &pt}) s->x.push_back(step);
      c3.y.push_back(v.value("corner_acc_3", 0.0));
      c5.y.push_back(v.value("corner_acc_5", 0.0));
      pt.y.push_back(v.value("point_acc_1px", 0.0));
    }
  }
  ETO_REQUIRE(rows > 0, "training log '{}' has no training rows", log_path);
  const cv::Mat a = LinePlot({loss}, {"training loss", "step", "loss", true});
  std::vector<Series> fine{pick, window};
  if (!mid.x.empty()) fine.push_back(mid);
  const cv::Mat b =
      exact.x.empty() && !(pick.x.empty() && window.x.empty())
          ? LinePlot(fine, {"fine stage (training batches)", "step", "%"})
          : LinePlot({exact, near}, {"coarse cell accuracy (training batches)", "step", "%"});
  const cv::Mat c = LinePlot({c3, c5, pt}, {"validation (held-apart photos)", "step", "%"});
  SaveImage(out, HConcat({a, b, c}));
  fmt::print("wrote {} ({} training rows, {} validations)\n", out, rows, c3.x.size());
}

}  // namespace

void AddPlotCommand(CLI::App& app) {
  auto args = std::make_shared<std::pair<std::string, std::string>>();
  CLI::App* cmd = app.add_subcommand("plot-log", "Plot a training log (loss, accuracy, validation)");
  cmd->add_option("log", args->first, "log.jsonl of a training run")->required();
  cmd->add_option("--out,-o", args->second, "picture to write (.png)")->required();
  cmd->callback([args] { RunPlotLog(args->first, args->second); });
}

}  // namespace eto::cli
