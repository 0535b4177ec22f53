#include "eto/matching/time_budget.h"

#include <algorithm>

#include "eto/util/timer.h"

namespace eto {

PassBudget::PassBudget(double budget_ms, std::function<double()> clock)
    : budget_ms_(budget_ms),
      clock_(clock ? std::move(clock) : [timer = Timer()] { return timer.ElapsedMs(); }),
      start_ms_(clock_()) {}

double PassBudget::ElapsedMs() const { return clock_() - start_ms_ + charged_ms_; }

void PassBudget::Record(double pixels, double ms) {
  ms_per_pixel_ = std::max(ms_per_pixel_, ms / std::max(1.0, pixels));
  largest_pass_ms_ = std::max(largest_pass_ms_, ms);
  recorded_ = true;
}

double PassBudget::Predict(double pixels) const {
  return std::max(ms_per_pixel_ * pixels, kMinShare * largest_pass_ms_);
}

bool PassBudget::Fits(double pixels, double reserve_pixels) const {
  if (!Limited()) return true;
  if (!recorded_) return false;
  const double reserve = reserve_pixels > 0 ? Predict(reserve_pixels) : 0.0;
  return ElapsedMs() + (1 + kMargin) * (Predict(pixels) + reserve) <= budget_ms_;
}

}  // namespace eto
