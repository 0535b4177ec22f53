#include "eto/io/plot.h"

#include <fmt/format.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace eto {

namespace {

const cv::Scalar kColours[] = {{180, 119, 31},  {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                               {189, 103, 148}, {75, 86, 140},  {194, 119, 227}, {127, 127, 127}};

// "Nice" tick step for a range.
double TickStep(double range, int target) {
  const double raw = range / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (raw <= m * mag) return m * mag;
  return 10 * mag;
}

}  // namespace

cv::Mat LinePlot(const std::vector<Series>& series, const PlotOptions& o) {
  cv::Mat img(o.height, o.width, CV_8UC3, cv::Scalar::all(255));
  const int left = 70, right = 20, top = 36, bottom = 46;
  const cv::Rect area(left, top, o.width - left - right, o.height - top - bottom);
  const auto ty = [&](double v) { return o.log_y ? std::log10(v) : v; };
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      const double y = s.y[i];
      if (!std::isfinite(s.x[i]) || !std::isfinite(y) || (o.log_y && y <= 0)) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, ty(y));
      y1 = std::max(y1, ty(y));
    }
  cv::putText(img, o.title, {left, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar::all(0), 1,
              cv::LINE_AA);
  cv::rectangle(img, area, cv::Scalar::all(0), 1);
  if (!std::isfinite(x0)) return img;  // nothing to draw
  if (x1 == x0) x1 = x0 + 1;
  if (y1 == y0) {
    y0 -= 0.5;
    y1 += 0.5;
  }
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  const auto px = [&](double x) { return area.x + (x - x0) / (x1 - x0) * area.width; };
  const auto py = [&](double y) {
    return area.y + area.height - (ty(y) - y0) / (y1 - y0) * area.height;
  };
  // Ticks and grid.
  const double xs = TickStep(x1 - x0, 6);
  for (double x = std::ceil(x0 / xs) * xs; x <= x1 + 1e-9; x += xs) {
    const int u = static_cast<int>(px(x));
    cv::line(img, {u, area.y}, {u, area.y + area.height}, cv::Scalar::all(225), 1);
    cv::putText(img, fmt::format("{:g}", x), {u - 14, area.y + area.height + 16},
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar::all(0), 1, cv::LINE_AA);
  }
  const double ys = TickStep(y1 - y0, 5);
  for (double y = std::ceil(y0 / ys) * ys; y <= y1 + 1e-9; y += ys) {
    const int v = static_cast<int>(area.y + area.height - (y - y0) / (y1 - y0) * area.height);
    cv::line(img, {area.x, v}, {area.x + area.width, v}, cv::Scalar::all(225), 1);
    const double label = o.log_y ? std::pow(10.0, y) : (std::abs(y) < 1e-9 * ys ? 0.0 : y);
    cv::putText(img, fmt::format("{:.3g}", label), {4, v + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
                cv::Scalar::all(0), 1, cv::LINE_AA);
  }
  cv::rectangle(img, area, cv::Scalar::all(0), 1);
  cv::putText(img, o.x_label, {area.x + area.width / 2 - 20, o.height - 10},
              cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar::all(0), 1, cv::LINE_AA);
  cv::putText(img, o.y_label + (o.log_y ? " (log)" : ""), {left, top - 4}, cv::FONT_HERSHEY_SIMPLEX,
              0.4, cv::Scalar::all(60), 1, cv::LINE_AA);
  // Lines and legend.
  for (size_t k = 0; k < series.size(); ++k) {
    const auto& s = series[k];
    const cv::Scalar colour = kColours[k % 8];
    std::vector<cv::Point> pts;
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || (o.log_y && s.y[i] <= 0)) continue;
      pts.emplace_back(static_cast<int>(px(s.x[i])), static_cast<int>(py(s.y[i])));
    }
    if (pts.size() == 1) cv::circle(img, pts[0], 3, colour, cv::FILLED, cv::LINE_AA);
    if (pts.size() > 1) cv::polylines(img, pts, false, colour, 2, cv::LINE_AA);
    const int ly = area.y + 16 + 18 * static_cast<int>(k);
    cv::line(img, {area.x + area.width - 170, ly - 4}, {area.x + area.width - 150, ly - 4}, colour,
             2);
    cv::putText(img, s.name, {area.x + area.width - 145, ly}, cv::FONT_HERSHEY_SIMPLEX, 0.42,
                cv::Scalar::all(0), 1, cv::LINE_AA);
  }
  return img;
}

cv::Mat HConcat(const std::vector<cv::Mat>& panels) {
  int h = 0;
  for (const auto& p : panels) h = std::max(h, p.rows);
  std::vector<cv::Mat> padded;
  for (const auto& p : panels) {
    cv::Mat q;
    cv::copyMakeBorder(p, q, 0, h - p.rows, 0, 0, cv::BORDER_CONSTANT, cv::Scalar::all(255));
    padded.push_back(q);
  }
  cv::Mat out;
  cv::hconcat(padded, out);
  return out;
}

}  // namespace eto
