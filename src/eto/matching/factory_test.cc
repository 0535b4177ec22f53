// The factory's defaults: MatcherOptions{} is the eto method with the model that ships in the
// repository, and that model recovers known homographies (a generated warp; OpenCV's graf
// pair with its true homography).
#include "eto/matching/factory.h"

#include <gtest/gtest.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "eto/geometry/homography.h"
#include "eto/testing/cli_run.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"

namespace eto {
namespace {

// Mean corner error (pixels) of the RANSAC homography of the default matcher's matches, and
// the number of matches.
std::pair<double, size_t> DefaultMatcherCornerError(const cv::Mat& a, const cv::Mat& b,
                                                    const cv::Matx33d& H) {
  const auto matcher = CreateMatcher(MatcherOptions{});
  EXPECT_EQ(matcher->Name(), "eto");
  const Matches m = matcher->Match(a, b);
  const auto fit = EstimateHomography(m.keypoints0, m.keypoints1, HomographyOptions{});
  if (!fit) return {1e9, m.size()};
  return {MeanCornerError(fit->H, H, a.size()), m.size()};
}

TEST(DefaultMatcher, IsTheShippedEtoModel) {
  const MatcherOptions o;
  EXPECT_EQ(o.method, "eto");
  EXPECT_TRUE(o.model_path.empty());
  EXPECT_TRUE(std::filesystem::exists(DefaultModelPath())) << DefaultModelPath();
  // A missing weights file is reported by its path.
  MatcherOptions missing;
  missing.model_path = testing::ScratchDir() + "/none.etow";
  try {
    CreateMatcher(missing);
    ADD_FAILURE() << "no error for a missing weights file";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("none.etow"), std::string::npos) << e.what();
  }
}

TEST(DefaultMatcher, RecoversAGeneratedWarp) {
  const cv::Matx33d H(0.9, -0.12, 60.0, 0.1, 0.95, 20.0, 1e-4, -5e-5, 1.0);
  const cv::Mat a = testing::MakeTexturedImage({640, 480}, 21);
  const cv::Mat b = testing::WarpImage(a, H, {640, 480});
  const auto [error, matches] = DefaultMatcherCornerError(a, b, H);
  EXPECT_GT(matches, 1000u);
  EXPECT_LT(error, 3.0);
}

TEST(DefaultMatcher, SolvesOpenCvGrafPair) {
  const auto graf = testing::OpenCvGrafPair();
  ASSERT_TRUE(graf) << "opencv-doc is missing: run scripts/setup.sh";
  const auto [error, matches] = DefaultMatcherCornerError(graf->image0, graf->image1, graf->H);
  EXPECT_GT(matches, 1000u);
  EXPECT_LT(error, 5.0);
}

// The default pipeline's matches on graf1 / graf3, recorded in testdata/graf13_METHOD.txt:
// the same count, column sums within 1e-3 px per match, the first 100 matches within 1e-3.
// A refactor that keeps behaviour keeps these; a deliberate change re-records them.
void ExpectRecordedGrafMatches(const std::string& method) {
  const auto graf = testing::OpenCvGrafPair();
  ASSERT_TRUE(graf) << "opencv-doc is missing: run scripts/setup.sh";
  MatcherOptions o;
  o.method = method;
  const Matches m = CreateMatcher(o)->Match(graf->image0, graf->image1);
  std::ifstream in(std::string(ETO_SOURCE_DIR) + "/src/eto/matching/testdata/graf13_" + method +
                   ".txt");
  ASSERT_TRUE(in) << "missing recorded matches for " << method;
  std::string line, key;
  size_t count = 0;
  double sums[5] = {};
  std::vector<std::array<double, 5>> first;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    if (line.rfind("count", 0) == 0) {
      ls >> key >> count;
    } else if (line.rfind("sums", 0) == 0) {
      ls >> key >> sums[0] >> sums[1] >> sums[2] >> sums[3] >> sums[4];
    } else {
      std::array<double, 5> r{};
      for (double& v : r) ls >> v;
      first.push_back(r);
    }
  }
  ASSERT_EQ(m.size(), count) << method;
  double got[5] = {};
  for (size_t i = 0; i < m.size(); ++i) {
    const double row[5] = {m.keypoints0[i].x, m.keypoints0[i].y, m.keypoints1[i].x,
                           m.keypoints1[i].y, m.confidence[i]};
    for (int c = 0; c < 5; ++c) got[c] += row[c];
    if (i < first.size())
      for (int c = 0; c < 5; ++c)
        EXPECT_NEAR(row[c], first[i][c], 1e-3) << method << " match " << i;
  }
  for (int c = 0; c < 5; ++c)
    EXPECT_NEAR(got[c], sums[c], 1e-3 * count) << method << " column " << c;
}

TEST(DefaultMatcher, ReproducesTheRecordedGrafMatches) { ExpectRecordedGrafMatches("eto"); }
TEST(SiftMatcher, ReproducesTheRecordedGrafMatches) { ExpectRecordedGrafMatches("sift"); }

// The fast preset drops the matches patch alignment cannot move (posed validation AUC@10
// +5.4, docs/EXPERIMENTS.md); the presets with view search keep them. On a generated warp
// every match fast returns lies on the truth.
TEST(Presets, FastDropsTheMatchesAlignmentCannotMove) {
  EXPECT_FALSE(MatcherOptions::FromPreset("fast").alignment.keep_unaligned);
  for (const char* name : {"default", "accurate", "pose"})
    EXPECT_TRUE(MatcherOptions::FromPreset(name).alignment.keep_unaligned) << name;
  const cv::Matx33d H(0.95, -0.06, 14.0, 0.05, 0.97, 6.0, 2e-5, -1e-5, 1.0);
  const cv::Mat a = testing::MakeTexturedImage({320, 256}, 12);
  const cv::Mat b = testing::WarpImage(a, H, a.size());
  size_t counts[2] = {0, 0}, far[2] = {0, 0};
  for (int keep = 0; keep < 2; ++keep) {
    MatcherOptions o = MatcherOptions::FromPreset("fast");
    o.alignment.keep_unaligned = keep == 1;
    const Matches m = CreateMatcher(o)->Match(a, b);
    counts[keep] = m.size();
    for (double e : TransferErrors(H, m.keypoints0, m.keypoints1)) far[keep] += e > 0.5;
  }
  EXPECT_GT(counts[0], 200u);
  EXPECT_LE(counts[0], counts[1]);
  EXPECT_LE(far[0], counts[0] / 50) << far[1] << " of " << counts[1] << " when kept";
}

// The shipped weights are the release artifact its checksum file names.
TEST(DefaultMatcher, ShippedModelMatchesItsChecksum) {
  const auto r =
      testing::RunShell(std::string("cd ") + ETO_SOURCE_DIR +
                        "/models && sha256sum --check --strict eto-small-v1.etow.sha256");
  EXPECT_EQ(r.status, 0) << r.output;
}

}  // namespace
}  // namespace eto
