// Line plots drawn with OpenCV (training curves, error curves), no plotting library needed.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace eto {

struct Series {
  std::string name;
  std::vector<double> x, y;  // same length; non-finite points are skipped
};

struct PlotOptions {
  std::string title, x_label, y_label;
  bool log_y = false;
  int width = 720, height = 420;
};

// One panel: axes with ticks, a line per series in distinct colours, a legend. 8-bit BGR.
cv::Mat LinePlot(const std::vector<Series>& series, const PlotOptions& options);

// Panels side by side (heights padded to the tallest).
cv::Mat HConcat(const std::vector<cv::Mat>& panels);

}  // namespace eto
