// A time budget for the optional matching passes (the view search's further views, the
// rewarp): a pass runs only when the time spent so far plus what it is predicted to cost fits
// the budget, so a hard pair returns the best result found in time instead of running every
// pass. The first pass always runs: it is the result a budget below one pass's time returns.
#pragma once

#include <functional>

namespace eto {

class PassBudget {
 public:
  // budget_ms <= 0: no budget (every pass fits). The clock starts at construction; `clock`
  // returns milliseconds (default: a steady clock).
  explicit PassBudget(double budget_ms, std::function<double()> clock = {});

  bool Limited() const { return budget_ms_ > 0; }
  // Time since the clock started, plus what Charge added.
  double ElapsedMs() const;
  // Counts `ms` spent before the clock started (an image's extraction done earlier).
  void Charge(double ms) { charged_ms_ += ms; }

  // Records a pass over `pixels` (both images' pixels) that took `ms`, including its checks.
  void Record(double pixels, double ms);
  // Whether a pass over `pixels` still fits, with `reserve_pixels` more kept for a later pass
  // (the rewarp after the view search). A pass is predicted at the largest cost per pixel
  // recorded, and at least kMinShare of the largest pass recorded (a shrunk view's fixed costs
  // do not shrink), plus a safety margin of kMargin; with nothing recorded, nothing fits.
  bool Fits(double pixels, double reserve_pixels = 0) const;
  // The predicted cost of a pass over `pixels` (ms; 0 with nothing recorded).
  double Predict(double pixels) const;

  static constexpr double kMinShare = 0.4;
  static constexpr double kMargin = 0.05;

 private:
  double budget_ms_;
  std::function<double()> clock_;
  double start_ms_;
  double charged_ms_ = 0;
  double ms_per_pixel_ = 0, largest_pass_ms_ = 0;
  bool recorded_ = false;
};

}  // namespace eto
