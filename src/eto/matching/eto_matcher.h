// The ETO network behind the Matcher interface.
#pragma once

#include <memory>

#include "eto/matching/matcher.h"
#include "eto/model/network.h"

namespace eto::model {

// Creates the "eto" matcher from options.model_path (a weights file), on options.device,
// computing in options.dtype. Thresholds < 0 in the options keep the model's own.
std::unique_ptr<Matcher> CreateEtoMatcher(const MatcherOptions& options);

// The matches network output `out` keeps for pair `b` of its batch (keypoints in the pixels
// the network saw), confidence = coarse x fine.
Matches KeptMatches(const NetworkOutput& out, int64_t b);

// d(x1)/d(x0) at each kept match of pair b (KeptMatches' order): the Jacobian at the source of
// the homography hypothesis its unit picked; the identity without hypotheses (base8).
std::vector<cv::Matx22f> KeptJacobians(const NetworkOutput& out, int64_t b);

// KeptMatches of pair b, then (given `alignment`: the eto matcher's default) their targets
// moved by patch alignment (eto/matching/patch_alignment.h) between image0 and image1, the
// images the network saw (unpadded, in the matches' pixels).
Matches FinalMatches(const NetworkOutput& out, int64_t b, const cv::Mat& image0,
                     const cv::Mat& image1, const PatchAlignmentOptions* alignment);

// Runs a network on two 8-bit images already at matching resolution (padded to multiples
// of 32 internally), then FinalMatches: matches in the images' pixels, confidence = coarse x
// fine. `times` gets the network's stages.
Matches MatchWithNetwork(EtoNetwork& network, const cv::Mat& image0, const cv::Mat& image1,
                         const torch::Device& device, bool bf16,
                         const PatchAlignmentOptions* alignment, StageTimes* times = nullptr);

}  // namespace eto::model
