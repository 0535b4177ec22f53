// The ETO network behind the Matcher interface.
#pragma once

#include <memory>

#include "eto/core/matcher.h"
#include "eto/model/network.h"

namespace eto::model {

// Creates the "eto" matcher from options.model_path (a weights file), on options.device,
// computing in options.dtype. Thresholds < 0 in the options keep the model's own.
std::unique_ptr<Matcher> CreateEtoMatcher(const MatcherOptions& options);

// The matches network output `out` keeps for pair `b` of its batch (keypoints in the pixels
// the network saw), confidence = coarse x fine.
Matches KeptMatches(const NetworkOutput& out, int64_t b);

// Runs a network on two 8-bit images already at matching resolution (padded to multiples
// of 32 internally); matches in the images' pixels, confidence = coarse x fine.
Matches MatchWithNetwork(EtoNetwork& network, const cv::Mat& image0, const cv::Mat& image1,
                         const torch::Device& device, bool bf16, StageTimes* times = nullptr);

}  // namespace eto::model
