// eto plot-log LOG.jsonl [--out FILE.png] [--table STEPS]: training loss and validation
// metrics of a run, as a picture and / or a table of window averages.
#include <fmt/format.h>

#include <map>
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

struct PlotArgs {
  std::string log, out;
  int table = 0;
};

// Prints each training-batch metric (and the loss) averaged over windows of `window` steps,
// as a Markdown table: the numbers a model card quotes.
void PrintTable(const std::map<std::string, std::vector<std::pair<double, double>>>& metrics,
                int window) {
  double last = 0;
  for (const auto& [name, values] : metrics)
    for (const auto& v : values) last = std::max(last, v.first);
  std::string head = "| steps |", rule = "|---|";
  for (const auto& kv : metrics) {
    head += " " + kv.first + " |";
    rule += "---|";
  }
  fmt::print("{}\n{}\n", head, rule);
  for (double lo = 0; lo < last; lo += window) {
    std::string row = fmt::format("| {}-{} |", lo, lo + window);
    for (const auto& kv : metrics) {
      double sum = 0;
      int n = 0;
      for (const auto& [step, value] : kv.second)
        if (step > lo && step <= lo + window) sum += value, ++n;
      row += n ? fmt::format(" {:.4g} |", sum / n) : " |";
    }
    fmt::print("{}\n", row);
  }
}

void RunPlotLog(const PlotArgs& args) {
  const std::string& log_path = args.log;
  std::istringstream in(ReadFile(log_path, "training log"));
  std::map<std::string, std::vector<std::pair<double, double>>> table;
  Series loss{"loss", {}, {}}, exact{"cell exact", {}, {}}, near{"cell within 1", {}, {}};
  Series c3{"corner acc <3px", {}, {}}, c5{"corner acc <5px", {}, {}}, pt{"point acc <1px", {}, {}};
  // The fine stage logs its own batch metrics instead of the coarse cell accuracy.
  Series pick{"segmentation pick ok", {}, {}}, window{"truth in refine window", {}, {}};
  Series own{"own cell ok", {}, {}};             // the bar the segmentation's pick has to clear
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
      table["loss"].emplace_back(step, j["loss"].get<double>());
      for (const auto& [name, value] : m.items())
        if (value.is_number()) table[name].emplace_back(step, value.get<double>());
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
      if (m.contains("seg_own_ok")) {
        own.x.push_back(step);
        own.y.push_back(100 * m["seg_own_ok"].get<double>());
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
  if (args.table > 0) PrintTable(table, args.table);
  if (args.out.empty()) return;
  const cv::Mat a = LinePlot({loss}, {"training loss", "step", "loss", true});
  std::vector<Series> fine{pick, window};
  if (!own.x.empty()) fine.push_back(own);
  if (!mid.x.empty()) fine.push_back(mid);
  const cv::Mat b =
      exact.x.empty() && !(pick.x.empty() && window.x.empty())
          ? LinePlot(fine, {"fine stage (training batches)", "step", "%"})
          : LinePlot({exact, near}, {"coarse cell accuracy (training batches)", "step", "%"});
  const cv::Mat c = LinePlot({c3, c5, pt}, {"validation (held-apart photos)", "step", "%"});
  SaveImage(args.out, HConcat({a, b, c}));
  fmt::print("wrote {} ({} training rows, {} validations)\n", args.out, rows, c3.x.size());
}

}  // namespace

void AddPlotCommand(CLI::App& app) {
  auto args = std::make_shared<PlotArgs>();
  CLI::App* cmd =
      app.add_subcommand("plot-log", "Plot a training log (loss, accuracy, validation)");
  cmd->add_option("log", args->log, "log.jsonl of a training run")->required();
  cmd->add_option("--out,-o", args->out, "picture to write (.png)");
  cmd->add_option("--table", args->table,
                  "also print each training metric averaged over windows of this many steps")
      ->check(CLI::PositiveNumber);
  cmd->callback([args] {
    ETO_REQUIRE(!args->out.empty() || args->table > 0, "give --out FILE.png and/or --table STEPS");
    RunPlotLog(*args);
  });
}

}  // namespace eto::cli
