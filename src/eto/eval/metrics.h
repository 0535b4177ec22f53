// Summary statistics of evaluation protocols.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <vector>

namespace eto {

// Area under the cumulative error curve up to `threshold`, normalised to [0, 1]: the
// SuperGlue / LoFTR pose AUC. Errors may be +inf (failed pairs count as never recalled).
// With the errors sorted, recall(e_k) = k / n is a step curve traced linearly from (0, 0)
// through each (e_k, k / n) and held flat from the last error below the threshold to it.
double CumulativeAuc(std::vector<double> errors, double threshold);

// Fraction of values strictly below `threshold` (0 for an empty list).
double FractionBelow(const std::vector<double>& values, double threshold);

// JSON has no infinity: a failed estimate (+inf error) is written as null.
nlohmann::json FiniteOrNull(double value);

// Median of values (0 for an empty list).
double Median(std::vector<double> values);

// The q-quantile of values (q in [0, 1]), linearly interpolated between the sorted values
// (numpy's default): Quantile(v, 0.5) == Median(v). 0 for an empty list.
double Quantile(std::vector<double> values, double q);

}  // namespace eto
