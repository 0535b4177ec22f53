#include "eto/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "eto/util/check.h"

namespace eto {

double CumulativeAuc(std::vector<double> errors, double threshold) {
  ETO_CHECK(threshold > 0.0, "threshold {}", threshold);
  if (errors.empty()) return 0.0;
  std::sort(errors.begin(), errors.end());
  const double n = static_cast<double>(errors.size());
  // Curve points (0, 0), (e_1, 1/n), ..., then (threshold, recall of the last e_k < t).
  double area = 0.0, prev_e = 0.0, prev_r = 0.0;
  for (size_t k = 0; k < errors.size() && errors[k] < threshold; ++k) {
    const double e = errors[k], r = (k + 1) / n;
    area += 0.5 * (r + prev_r) * (e - prev_e);
    prev_e = e;
    prev_r = r;
  }
  area += prev_r * (threshold - prev_e);
  return area / threshold;
}

double FractionBelow(const std::vector<double>& values, double threshold) {
  if (values.empty()) return 0.0;
  const auto n =
      std::count_if(values.begin(), values.end(), [&](double v) { return v < threshold; });
  return static_cast<double>(n) / values.size();
}

nlohmann::json FiniteOrNull(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  if (values.size() % 2 == 1) return values[mid];
  const double hi = values[mid];
  const double lo = *std::max_element(values.begin(), values.begin() + mid);
  return 0.5 * (lo + hi);
}

double Quantile(std::vector<double> values, double q) {
  ETO_REQUIRE(q >= 0 && q <= 1, "quantile must be in [0, 1], got {}", q);
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double at = q * static_cast<double>(values.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(at));
  const size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (at - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

}  // namespace eto
