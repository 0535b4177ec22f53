// End-to-end runs of the `eto` binary on generated images.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <regex>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <nlohmann/json.hpp>

#include "eto/data/colmap_model.h"
#include "eto/data/pairs.h"
#include "eto/io/image_io.h"
#include "eto/matching/factory.h"
#include "eto/model/weights.h"
#include "eto/testing/cli_run.h"
#include "eto/testing/scratch.h"
#include "eto/util/fs.h"

namespace eto {
namespace {

using testing::CliRun;
CliRun Eto(const std::string& args) { return testing::RunEto(args); }

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::ScratchDir();
    const cv::Mat a = testing::MakeTexturedImage({640, 480}, 31);
    cv::imwrite(dir_ + "/a.png", a);
    cv::imwrite(dir_ + "/b.png", testing::WarpImage(a, H_, {640, 480}));
  }
  // A folder of 4 generated photos and a tiny recipe on them (plus `extra` JSON members).
  std::string PhotoRecipe(const std::string& extra = "") const {
    std::filesystem::create_directories(dir_ + "/photos");
    for (int i = 0; i < 4; ++i)
      cv::imwrite(fmt::format("{}/photos/p{}.png", dir_, i),
                  testing::MakeTexturedImage({160, 128}, 70 + i));
    WriteFileAtomic(dir_ + "/recipe.json",
                    R"({"preset": "tiny", "photos": "photos", "validation_every": 2,
                        "cache_side": 128, "width": 64, "height": 64)" +
                        extra + "}");
    return dir_ + "/recipe.json";
  }
  std::string dir_;
  const cv::Matx33d H_{0.95, -0.08, 30, 0.07, 0.97, 15, 5e-5, 0, 1};
};

TEST_F(Cli, MatchWritesJsonTextAndPicture) {
  const CliRun r = Eto(fmt::format(
      "match {0}/a.png {0}/b.png --method sift --out {0}/m.json --viz {0}/v.png", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/m.json", "json"));
  EXPECT_EQ(j["method"], "sift");
  EXPECT_GT(j["num_matches"].get<int>(), 200);
  ASSERT_EQ(j["matches"][0].size(), 5u);
  EXPECT_EQ(j["size0"][0], 640);
  // Most matches agree with the true homography.
  int good = 0;
  for (const auto& m : j["matches"]) {
    const cv::Vec3d q = H_ * cv::Vec3d(m[0].get<double>(), m[1].get<double>(), 1.0);
    if (std::hypot(q[0] / q[2] - m[2].get<double>(), q[1] / q[2] - m[3].get<double>()) < 2.0)
      ++good;
  }
  EXPECT_GT(good, 0.9 * j["num_matches"].get<int>());
  const cv::Mat viz = LoadImage(dir_ + "/v.png");
  EXPECT_EQ(viz.size(), cv::Size(1280, 480));

  const CliRun t = Eto(fmt::format("match {0}/a.png {0}/b.png --method orb --out {0}/m.txt", dir_));
  ASSERT_EQ(t.status, 0) << t.output;
  const std::string text = ReadFile(dir_ + "/m.txt", "txt");
  EXPECT_GT(std::count(text.begin(), text.end(), '\n'), 100);
  EXPECT_EQ(t.output.find("matched at"), std::string::npos) << t.output;  // not resized
  const CliRun small =
      Eto(fmt::format("match {0}/a.png {0}/b.png --method orb --resize 320", dir_));
  ASSERT_EQ(small.status, 0) << small.output;
  EXPECT_NE(small.output.find("on 640x480 and 640x480, matched at 320x240 and 320x240"),
            std::string::npos)
      << small.output;
}

TEST_F(Cli, BadInputsGiveClearErrorsAndExitCode2) {
  CliRun r = Eto(fmt::format("match {0}/missing.png {0}/b.png", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("missing.png' does not exist"), std::string::npos) << r.output;

  WriteFileAtomic(dir_ + "/corrupt.png", "garbage");
  r = Eto(fmt::format("match {0}/corrupt.png {0}/b.png", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("could not be decoded"), std::string::npos) << r.output;

  r = Eto(fmt::format("match {0}/a.png {0}/b.png --method nope", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("unknown matching method 'nope'"), std::string::npos) << r.output;

  r = Eto(fmt::format("match {0}/a.png {0}/b.png --out /nonexistent_dir/m.json", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("does not exist"), std::string::npos) << r.output;

  r = Eto("match");
  EXPECT_EQ(r.status, 2);
  r = Eto("--help");
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.output.find("match"), std::string::npos);
}

TEST_F(Cli, EvalHomographyWritesReportAndRejectsMalformedPairs) {
  std::string line = "a.png b.png";
  for (int i = 0; i < 9; ++i) line += fmt::format(" {}", H_.val[i]);
  WriteFileAtomic(dir_ + "/pairs.txt", line + " synth\n");
  CliRun r =
      Eto(fmt::format("eval homography --pairs {0}/pairs.txt --method sift,orb --json {0}/r.json "
                      "-q --plot {0}/c.png",
                      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(LoadImage(dir_ + "/c.png").cols, 720);  // the error curves of both methods
  EXPECT_EQ(Eto(fmt::format("eval homography --pairs {0}/pairs.txt --plot {0}/c.txt", dir_)).status,
            2);
  EXPECT_NE(r.output.find("ALL"), std::string::npos) << r.output;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/r.json", "json"));
  ASSERT_TRUE(j.is_array());
  EXPECT_EQ(j[0]["method"], "sift");
  EXPECT_EQ(j[1]["method"], "orb");
  EXPECT_DOUBLE_EQ(j[0]["corner_acc"]["3"].get<double>(), 100.0);

  WriteFileAtomic(dir_ + "/bad.txt", line + " synth\na.png b.png 1 2\n");
  r = Eto(fmt::format("eval homography --pairs {0}/bad.txt", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("bad.txt:2:"), std::string::npos) << r.output;

  r = Eto(fmt::format("eval pose --pairs {0}/pairs.txt", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("expected 38 tokens"), std::string::npos) << r.output;
}

// `eto bench --pipeline` times every stage of each method and preset over a pair list; the
// stages of a pair add up to no more than its time.
TEST_F(Cli, BenchPipelineTimesEveryStage) {
  WriteFileAtomic(dir_ + "/pairs.txt",
                  "# name0 name1 [anything]\na.png b.png 1 2 3\nb.png a.png\n");
  CliRun r = Eto(fmt::format(
      "--threads 2 bench --pipeline {0}/pairs.txt --methods eto,sift --presets fast,default "
      "--json {0}/p.json",
      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("median"), std::string::npos) << r.output;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/p.json", "json"));
  EXPECT_EQ(j["pairs"], 2);
  EXPECT_EQ(j["resize"], "max:640");
  ASSERT_EQ(j["rows"].size(), 3u);
  for (const auto& row : j["rows"]) {
    SCOPED_TRACE(row.dump());
    const double median = row["median_ms"], p90 = row["p90_ms"];
    EXPECT_GT(median, 0);
    EXPECT_GE(p90, median);
    double stages = 0, pairs = 0;
    for (const auto& [stage, ms] : row["mean_stage_ms"].items()) stages += ms.get<double>();
    for (const auto& ms : row["pair_ms"]) pairs += ms.get<double>() / 2;
    EXPECT_LE(stages, pairs * 1.001);
    // The Match() call is the pair less its decoding and its estimator.
    ASSERT_EQ(row["match_ms"].size(), 2u);
    for (int i = 0; i < 2; ++i) {
      const double match = row["match_ms"][i], pair = row["pair_ms"][i];
      EXPECT_GT(match, 0);
      EXPECT_LT(match, pair);
    }
    const auto& st = row["mean_stage_ms"];
    double matches = 0;
    for (const auto& ms : row["match_ms"]) matches += ms.get<double>() / 2;
    EXPECT_LE(matches + st["decode"].get<double>() + st["estimator"].get<double>(), pairs * 1.001);
    EXPECT_GE(row["match_p90_ms"].get<double>(), row["match_median_ms"].get<double>());
    EXPECT_GT(stages, pairs * 0.5);  // the stages account for most of the time
    for (const char* stage : {"decode", "resize", "estimator"})
      EXPECT_TRUE(row["mean_stage_ms"].contains(stage)) << stage;
  }
  const auto& fast = j["rows"][0];
  EXPECT_EQ(fast["method"], "eto");
  EXPECT_EQ(fast["preset"], "fast");
  for (const char* stage : {"backbone", "transformer", "refinement", "patch alignment"})
    EXPECT_TRUE(fast["mean_stage_ms"].contains(stage)) << stage;
  EXPECT_EQ(fast["passes_per_pair"], 1.0);  // fast: one pass, no rewarp
  EXPECT_GE(j["rows"][1]["passes_per_pair"].get<double>(), 1.0);
  const auto& sift = j["rows"][2];
  EXPECT_EQ(sift["method"], "sift");
  EXPECT_TRUE(sift["mean_stage_ms"].contains("detect"));
  EXPECT_TRUE(sift["mean_stage_ms"].contains("descriptor matching"));
  EXPECT_FALSE(sift["mean_stage_ms"].contains("backbone"));

  r = Eto(fmt::format("bench --pipeline {0}/pairs.txt --methods eto --presets quick", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("fast"), std::string::npos) << r.output;  // names the presets
  r = Eto(fmt::format("bench --pipeline {0}/none.txt", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  WriteFileAtomic(dir_ + "/one.txt", "a.png\n");
  r = Eto(fmt::format("bench --pipeline {0}/one.txt --methods sift", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("one.txt:1"), std::string::npos) << r.output;
}

// `eto eval pose --scenes`: scenes given by a SuperGlue pair list or by a COLMAP model with a
// plain pair list give the same per-pair figures, and the pooled figures cover both.
TEST_F(Cli, EvalPoseOverScenesFromPairListsAndColmapModels) {
  namespace fs = std::filesystem;
  // A textured plane 5 m in front of camera 0; camera 1 turned and moved: image 1 is image 0
  // through the plane's homography.
  const cv::Matx33d K(500, 0, 320, 0, 500, 240, 0, 0, 1);
  cv::Matx33d R;
  cv::Rodrigues(cv::Vec3d(0.02, 0.12, -0.03), R);
  const cv::Vec3d t(-0.6, 0.05, 0.1);
  const cv::Matx33d H = K * (R + t * cv::Vec3d(0, 0, 1).t() * (1.0 / 5)) * K.inv();
  const cv::Mat a = testing::MakeTexturedImage({640, 480}, 44);
  for (const char* scene : {"sA", "sB"}) {
    fs::create_directories(fmt::format("{}/{}/images", dir_, scene));
    cv::imwrite(fmt::format("{}/{}/images/a.png", dir_, scene), a);
    cv::imwrite(fmt::format("{}/{}/images/b.png", dir_, scene),
                testing::WarpImage(a, H, {640, 480}));
  }
  std::string line = "images/a.png images/b.png 0 0";
  for (int k = 0; k < 2; ++k)
    for (int i = 0; i < 9; ++i) line += fmt::format(" {:.17g}", K.val[i]);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c)
      line += fmt::format(" {:.17g}", r < 3 ? (c < 3 ? R(r, c) : t[r]) : (c == 3 ? 1.0 : 0.0));
  WriteFileAtomic(dir_ + "/sA/pairs_with_gt.txt", line + "\n");
  ColmapModel model;
  model.cameras[1] = {1, "PINHOLE", 640, 480, {500, 500, 320, 240}};
  model.images[1] = {1, {1, 0, 0, 0}, {0, 0, 0}, 1, "a.png", {}, {}};
  model.images[2] = {2, RotationToQuaternion(R), t, 1, "b.png", {}, {}};
  WriteColmapModelText(model, dir_ + "/sB/sparse");
  WriteFileAtomic(dir_ + "/sB/pairs.txt", "a.png b.png\n");

  CliRun r = Eto(fmt::format(
      "eval pose --scenes {0}/sA,{0}/sB --method sift --resize none -q --json {0}/r.json", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("pooled over 2 scenes"), std::string::npos) << r.output;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/r.json", "json"));
  EXPECT_EQ(j["pairs"], 2);
  ASSERT_TRUE(j["scenes"].contains("sA") && j["scenes"].contains("sB")) << j.dump();
  const auto& pa = j["scenes"]["sA"]["per_pair"][0];
  const auto& pb = j["scenes"]["sB"]["per_pair"][0];
  EXPECT_EQ(pa["scene"], "sA");
  EXPECT_EQ(pa["pose_error_deg"], pb["pose_error_deg"]);  // the same pair, the same truth
  EXPECT_LT(pa["pose_error_deg"].get<double>(), 5.0);
  EXPECT_EQ(j["per_pair"][1]["scene"], "sB");

  // scripts/paired-auc.py tells pooled scenes' pairs apart by scene, also where two scenes
  // name their images alike (sC is a copy of sA).
  fs::copy(dir_ + "/sA", dir_ + "/sC", fs::copy_options::recursive);
  r = Eto(fmt::format(
      "eval pose --scenes {0}/sA,{0}/sC --method sift --resize none -q --json {0}/r2.json", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  r =
      testing::RunShell(fmt::format("{0}/scripts/paired-auc.py --threshold 10 --resamples 50 "
                                    "two={1}/r2.json,{1}/r2.json 2>&1",
                                    ETO_SOURCE_DIR, dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(std::regex_search(r.output, std::regex(R"(\npooled +2 )"))) << r.output;

  EXPECT_EQ(
      Eto(fmt::format("eval pose --scenes {0}/sA --pairs {0}/sA/pairs_with_gt.txt", dir_)).status,
      2);
  r = Eto(fmt::format("eval pose --scenes {0}", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("neither pairs_with_gt.txt"), std::string::npos) << r.output;
  WriteFileAtomic(dir_ + "/sB/pairs.txt", "a.png c.png\n");
  r = Eto(fmt::format("eval pose --scenes {0}/sB", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("'c.png' is not in the COLMAP model"), std::string::npos) << r.output;
}

// `eto validate` runs a recipe's validation (held-apart photos) on a weights file, on as many
// pairs as asked and with the thresholds asked; a missing model or a bad threshold is a usage
// error.
TEST_F(Cli, ValidateReportsTheRecipesValidationMetrics) {
  PhotoRecipe();
  CliRun r = Eto(fmt::format("model init --network tiny --variant full-m2 --out {0}/m.etow", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  r = Eto(fmt::format("validate --config {0}/recipe.json --model {0}/m.etow --pairs 5", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json v = nlohmann::json::parse(r.output.substr(r.output.find('{')));
  EXPECT_EQ(v["pairs"], 5);
  EXPECT_TRUE(v.contains("corner_acc_3") && v.contains("point_acc_1px")) << r.output;
  EXPECT_TRUE(v["batch_metrics"].contains("unit_err_px")) << r.output;  // the log's batch metrics
  // Two-layer validation pairs: the segmentation's figures are among the batch metrics.
  r = Eto(fmt::format(
      "validate --config {0}/recipe.json --model {0}/m.etow --pairs 4 --foreground 1", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json layered = nlohmann::json::parse(r.output.substr(r.output.find('{')));
  EXPECT_EQ(layered["foreground"], 1.0);
  EXPECT_TRUE(layered["batch_metrics"].contains("seg_own_ok")) << r.output;
  EXPECT_EQ(
      Eto(fmt::format("validate --config {0}/recipe.json --model {0}/m.etow --foreground 2", dir_))
          .status,
      2);
  // Thresholds of 0 keep every candidate: at least as many matches as the model's own.
  r =
      Eto(fmt::format("validate --config {0}/recipe.json --model {0}/m.etow --pairs 5 "
                      "--set coarse_threshold=0 --set fine_threshold=0",
                      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json all = nlohmann::json::parse(r.output.substr(r.output.find('{')));
  EXPECT_GE(all["mean_matches"].get<double>(), v["mean_matches"].get<double>());
  EXPECT_GT(all["mean_matches"].get<double>(), 0);
  r = Eto(fmt::format(
      "validate --config {0}/recipe.json --model {0}/m.etow --set coarse_threshold=1", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("thresholds must lie in [0, 1)"), std::string::npos) << r.output;
  r = Eto(fmt::format("validate --config {0}/recipe.json --model {0}/none.etow", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
}

// `eto sample-pairs` draws a recipe's pairs side by side; a two-layer recipe's foreground
// correspondences are drawn in magenta.
TEST_F(Cli, SamplePairsWritesTheRecipesPairs) {
  const std::string recipe =
      PhotoRecipe(R"(, "foreground": {"probability": 1.0, "size_min": 0.3})");
  CliRun r = Eto(fmt::format("sample-pairs --config {} --out {}/s --count 2 --first 3 --grid 8",
                             recipe, dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  for (const int i : {3, 4}) {
    const cv::Mat im = cv::imread(fmt::format("{}/s/pair_{:06d}.png", dir_, i));
    ASSERT_FALSE(im.empty()) << i;
    EXPECT_EQ(im.cols, 128);
    EXPECT_EQ(im.rows, 64);
    cv::Mat magenta;
    cv::inRange(im, cv::Scalar(250, 0, 250), cv::Scalar(255, 5, 255), magenta);
    EXPECT_GT(cv::countNonZero(magenta), 10) << i;
  }
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/s/pair_000005.png"));
  r = Eto(fmt::format("sample-pairs --config {}/none.json --out {}/s", dir_, dir_));
  EXPECT_EQ(r.status, 2) << r.output;
}

// `eto sample-pairs --eval-list` writes an evaluation set whose homographies map each image 0
// onto its image 1 (the foreground layer left out), readable by `eto eval homography`.
TEST_F(Cli, SamplePairsWritesAnEvaluationSet) {
  const std::string recipe = PhotoRecipe(R"(, "foreground": {"probability": 1.0})");
  CliRun r = Eto(fmt::format(
      "sample-pairs --config {} --out {}/e --count 3 --validation --eval-list", recipe, dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::vector<HomographyPair> pairs = ReadHomographyPairs(dir_ + "/e/pairs.txt");
  ASSERT_EQ(pairs.size(), 3u);
  for (const HomographyPair& p : pairs) {
    const cv::Mat a = cv::imread(p.image0, cv::IMREAD_GRAYSCALE),
                  b = cv::imread(p.image1, cv::IMREAD_GRAYSCALE);
    ASSERT_EQ(a.size(), cv::Size(64, 64)) << p.image0;
    EXPECT_EQ(p.group, "synthetic");
    // Image 0 warped by H correlates with image 1 where it lands; unwarped it does not.
    const auto correlation = [&](const cv::Matx33d& H) {
      cv::Mat warped, mask;
      cv::warpPerspective(a, warped, cv::Mat(H), b.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                          0);
      cv::warpPerspective(cv::Mat(a.size(), CV_8U, cv::Scalar(255)), mask, cv::Mat(H), b.size(),
                          cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
      cv::erode(mask, mask, cv::Mat(), {-1, -1}, 2);
      cv::Mat x, y, result;
      warped.convertTo(x, CV_32F);
      b.convertTo(y, CV_32F);
      cv::Scalar mx, sx, my, sy;
      cv::meanStdDev(x, mx, sx, mask);
      cv::meanStdDev(y, my, sy, mask);
      cv::multiply(x - mx[0], y - my[0], result);
      return cv::mean(result, mask)[0] / (sx[0] * sy[0] + 1e-9);
    };
    EXPECT_GT(correlation(p.H), 0.7) << p.image0;
    EXPECT_GT(correlation(p.H), correlation(cv::Matx33d::eye()) + 0.2) << p.image0;
  }
  r = Eto(
      fmt::format("eval homography --pairs {}/e/pairs.txt --method sift --resize none -q", dir_));
  EXPECT_EQ(r.status, 0) << r.output;
}

// `eto render-rooms` writes rooms that `eval pose` evaluates and `train` trains on (half the
// steps from the rooms, half from homography pairs).
// scripts/posed-gt.py triangulates a scene of known cameras and poses (a generated room, whose
// depth is exact) with COLMAP: the kept points lie at the rendered depth.
TEST_F(Cli, PosedGroundTruthTriangulatesAGeneratedRoomAtItsDepth) {
  ASSERT_EQ(testing::RunShell("command -v colmap").status, 0)
      << "colmap is not installed: run scripts/setup.sh --tests (as root)";
  // Real photos (Debian's opencv-doc) as textures: SIFT finds too little on generated noise.
  std::filesystem::create_directories(dir_ + "/photos");
  for (const char* name : {"baboon", "building", "fruits", "orange", "messi5", "home", "board",
                           "apple", "butterfly"}) {
    const std::string from = fmt::format("/usr/share/doc/opencv-doc/examples/data/{}.jpg", name);
    ASSERT_TRUE(std::filesystem::exists(from)) << from << ": run scripts/setup.sh --tests";
    std::filesystem::copy_file(from, fmt::format("{}/photos/{}.jpg", dir_, name));
  }
  CliRun r = Eto(fmt::format(
      "render-rooms --photos {0}/photos --out {0}/rooms --rooms 1 --views 8 --cache-side 360",
      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string room = dir_ + "/rooms/room_00000";
  r = testing::RunShell(
      fmt::format("{}/scripts/posed-gt.py {} {}/gt --threads 1 2>&1", ETO_SOURCE_DIR, room, dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const ColmapModel gt = ReadColmapModel(dir_ + "/gt/sparse");
  const ColmapModel known = ReadColmapModel(room + "/sparse");
  ASSERT_EQ(gt.images.size(), known.images.size());
  std::vector<double> errors;
  for (const auto& [id, im] : gt.images) {
    const ColmapImage* truth = known.FindImage(im.name);
    ASSERT_NE(truth, nullptr) << im.name;
    EXPECT_LT(cv::norm(im.R() - truth->R()), 1e-9) << "poses stay as given";
    EXPECT_LT(cv::norm(im.t - truth->t), 1e-9);
    std::string depth_name = im.name;
    depth_name.replace(depth_name.find("color/"), 6, "depth/");
    depth_name.replace(depth_name.rfind(".jpg"), 4, ".png");
    const cv::Mat depth = cv::imread(room + "/" + depth_name, cv::IMREAD_UNCHANGED);
    ASSERT_EQ(depth.type(), CV_16U) << depth_name;
    for (size_t k = 0; k < im.points2d.size(); ++k) {
      if (im.point3d_ids[k] < 0) continue;
      const cv::Vec3d X = im.R() * gt.points.at(im.point3d_ids[k]).xyz + im.t;
      const cv::Point p(static_cast<int>(std::lround(im.points2d[k].x)),
                        static_cast<int>(std::lround(im.points2d[k].y)));
      if (p.x < 0 || p.y < 0 || p.x >= depth.cols || p.y >= depth.rows) continue;
      const double d = depth.at<uint16_t>(p) / 1000.0;
      if (d > 0) errors.push_back(std::abs(X[2] - d) / d);
    }
  }
  ASSERT_GT(errors.size(), 300u) << r.output;
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2];
  const double far = static_cast<double>(std::count_if(errors.begin(), errors.end(),
                                                       [](double e) { return e > 0.05; })) /
                     errors.size();
  EXPECT_LT(median, 0.005) << "median relative depth error";
  EXPECT_LT(far, 0.01) << "share of observations more than 5 % off";
  std::printf(
      "posed-gt on a generated room: %zu observations, median relative depth error "
      "%.5f, %.4f beyond 5 %%\n",
      errors.size(), median, far);
}

TEST_F(Cli, RenderRoomsFeedEvalPoseAndTraining) {
  const std::string recipe = PhotoRecipe(fmt::format(
      R"(, "width": 160, "height": 128, "steps": 2, "depth_layout": "scannet",
         "depth_root": "{0}/rooms", "depth_pairs": "{0}/rooms/pairs.txt", "depth_share": 0.5)",
      dir_));
  CliRun r =
      Eto(fmt::format("render-rooms --photos {0}/photos --validation-every 2 --cache-side 128 "
                      "--out {0}/rooms --rooms 2 --size 160x128 --min-overlap 0.2",
                      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::vector<PosePair> pairs = ReadPosePairs(dir_ + "/rooms/pairs_with_gt.txt");
  ASSERT_FALSE(pairs.empty()) << r.output;
  EXPECT_EQ(cv::imread(pairs[0].image0).size(), cv::Size(160, 128));
  r = Eto(fmt::format("eval pose --pairs {}/rooms/pairs_with_gt.txt --method sift --resize none -q",
                      dir_));
  EXPECT_EQ(r.status, 0) << r.output;
  r = Eto(fmt::format("train --config {0} --out {1}/run --quiet", recipe, dir_));
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("trained to step 2 of 2"), std::string::npos) << r.output;
}

// The rooms' clutter and blank walls are options of the command; bad values name the field.
// scripts/reproduce-model.sh, the chain that made the shipped model, from a data root: its
// first two steps at 2 training steps each, on generated photos; a second run skips them.
TEST_F(Cli, ReproduceModelScriptRunsTheChainsFirstSteps) {
  std::filesystem::create_directories(dir_ + "/data/train");
  for (int i = 0; i < 40; ++i)
    cv::imwrite(fmt::format("{}/data/train/p{:02}.png", dir_, i),
                testing::MakeTexturedImage({480, 400}, 100 + i));
  const std::string command = fmt::format(
      "ETO_BUILD_DIR={0} {1}/scripts/reproduce-model.sh {2}/data {2}/runs --steps 2 "
      "--through 2 --threads 1 2>&1",
      ETO_BUILD_DIR, ETO_SOURCE_DIR, dir_);
  CliRun r = testing::RunShell(command);
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* run : {"cpu-coarse", "cpu-coarse-pos"}) {
    const nlohmann::json state = nlohmann::json::parse(
        ReadFile(fmt::format("{}/runs/{}/checkpoint/state.json", dir_, run), "state"));
    EXPECT_EQ(state["step"], 2) << run;
  }
  // The second step started from the first one's weights (the recipe's ${ETO_RUNS} init).
  const nlohmann::json config =
      nlohmann::json::parse(ReadFile(dir_ + "/runs/cpu-coarse-pos/config.json", "config"));
  EXPECT_EQ(config["init"], dir_ + "/runs/cpu-coarse/checkpoint/model.etow");
  r = testing::RunShell(command);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("step 1 (cpu-coarse): done"), std::string::npos) << r.output;
  // Without the data root's photos: a message, not a half-made run.
  r = testing::RunShell(
      fmt::format("{0}/scripts/reproduce-model.sh {1}/none {1}/runs2 2>&1", ETO_SOURCE_DIR, dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/runs2"));
}

// --threads above the cores is capped (with a notice) instead of oversubscribing them, and
// may follow the command's name.
TEST_F(Cli, ThreadsAreCappedAtTheCoresAndMayFollowTheCommand) {
  CliRun r = Eto(fmt::format("--threads 1000 match {0}/a.png {0}/b.png --method orb", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("cores available"), std::string::npos) << r.output;
  r = Eto(fmt::format("match {0}/a.png {0}/b.png --method orb --threads 1", dir_));
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(r.output.find("cores available"), std::string::npos) << r.output;
  // An output format it cannot write is refused before matching, not written as another one.
  r = Eto(fmt::format("match {0}/a.png {0}/b.png --method orb --out {0}/m.csv", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find(".json"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/m.csv"));
  // A threshold of 0 says what is wrong in a sentence, not as a 300-digit range.
  r = Eto(fmt::format("eval homography --pairs {0}/none.txt --ransac-px 0", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_LT(r.output.size(), 400u) << r.output;
}

// A JPEG cut short is refused (exit 2, its name in the message) by every command that reads
// images, where it used to be matched with grey rows.
TEST_F(Cli, TruncatedJpegsAreRefusedByEveryCommand) {
  std::vector<uchar> jpg;
  cv::imencode(".jpg", cv::imread(dir_ + "/a.png"), jpg);
  std::filesystem::create_directories(dir_ + "/cut");
  WriteFileAtomic(dir_ + "/cut/a.jpg", std::string(jpg.begin(), jpg.begin() + jpg.size() / 2));
  cv::imwrite(dir_ + "/cut/b.png", cv::imread(dir_ + "/b.png"));
  CliRun r = Eto(fmt::format("match {0}/cut/a.jpg {0}/b.png --method orb", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("truncated JPEG"), std::string::npos) << r.output;
  std::string line = "a.jpg b.png";
  for (int i = 0; i < 9; ++i) line += fmt::format(" {}", H_.val[i]);
  WriteFileAtomic(dir_ + "/cut/pairs.txt", line + "\n");
  r = Eto(fmt::format("eval homography --pairs {0}/cut/pairs.txt --method orb -q", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("truncated JPEG"), std::string::npos) << r.output;
  r = Eto(
      fmt::format("match-pairs --images {0}/cut --exhaustive --method orb --out {0}/cut.db", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("truncated JPEG"), std::string::npos) << r.output;
}

// A match database knows its model by content and its settings in effect: the shipped model
// named or not is one matcher, a renamed copy too; a file changed in place by `model set` is
// another, and resuming with it is refused.
TEST_F(Cli, MatchPairsDatabasesIdentifyTheModelByContent) {
  std::filesystem::create_directories(dir_ + "/two");
  std::filesystem::copy_file(dir_ + "/a.png", dir_ + "/two/a.png");
  std::filesystem::copy_file(dir_ + "/b.png", dir_ + "/two/b.png");
  ASSERT_EQ(Eto(fmt::format("model init --network tiny --out {0}/m.etow", dir_)).status, 0);
  const std::string run =
      fmt::format("match-pairs --images {0}/two --exhaustive --preset fast --out {0}/", dir_);
  CliRun r = Eto(run + fmt::format("x.db --model {}/m.etow", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  std::filesystem::copy_file(dir_ + "/m.etow", dir_ + "/copy.etow");
  r = Eto(run + fmt::format("x.db --model {}/copy.etow", dir_));
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("1 already stored"), std::string::npos) << r.output;
  ASSERT_EQ(Eto(fmt::format("model set {0}/m.etow --set fine_threshold=0.05", dir_)).status, 0);
  r = Eto(run + fmt::format("x.db --model {}/m.etow", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("use the same options"), std::string::npos) << r.output;
  // The shipped model, by default or by its path.
  ASSERT_EQ(Eto(run + "s.db").status, 0);
  r = Eto(run + "s.db --model " + DefaultModelPath());
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("1 already stored"), std::string::npos) << r.output;
}

TEST_F(Cli, RenderRoomsClutterOptions) {
  PhotoRecipe();  // the photos
  const std::string base = fmt::format(
      "render-rooms --photos {0}/photos --validation-every 2 "
      "--cache-side 128 --rooms 1 --size 96x64 --min-overlap 0.1",
      dir_);
  CliRun r = Eto(base + fmt::format(" --out {}/clutter --boxes-min 10 --boxes-max 12 --box-min 0.1 "
                                    "--box-max 0.4 --plain-share 1",
                                    dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("wrote 1 rooms"), std::string::npos) << r.output;
  r = Eto(base + fmt::format(" --out {}/bad --boxes-min 8 --boxes-max 3", dir_));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("boxes_min <= boxes_max"), std::string::npos) << r.output;
  r = Eto(base + fmt::format(" --out {}/bad --plain-share 1.5", dir_));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("plain_share"), std::string::npos) << r.output;
}

// `eto plot-log` draws a run's curves and prints window averages of its training metrics.
TEST_F(Cli, PlotLogDrawsAndTabulatesARun) {
  std::string log;
  for (int step = 5; step <= 20; step += 5)
    log += fmt::format(
               R"({{"step": {}, "loss": {}, "metrics": {{"seg_own_ok": 0.5, "seg_pick_ok": {}}}}})",
               step, 100 - step, step <= 10 ? 0.2 : 0.4) +
           "\n";
  log +=
      R"({"step": 20, "validation": {"corner_acc_3": 50.0, "corner_acc_5": 60.0, "point_acc_1px": 9.0}})";
  WriteFileAtomic(dir_ + "/log.jsonl", log + "\nnot json\n");
  CliRun r = Eto(fmt::format("plot-log {0}/log.jsonl --out {0}/curve.png --table 10", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_FALSE(cv::imread(dir_ + "/curve.png").empty());
  EXPECT_NE(r.output.find("| steps | loss | seg_own_ok | seg_pick_ok |"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("| 0-10 | 92.5 | 0.5 | 0.2 |"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("| 10-20 | 82.5 | 0.5 | 0.4 |"), std::string::npos) << r.output;
  EXPECT_EQ(Eto(fmt::format("plot-log {0}/log.jsonl", dir_)).status, 2);  // neither output
  WriteFileAtomic(dir_ + "/empty.jsonl", "");
  EXPECT_EQ(Eto(fmt::format("plot-log {0}/empty.jsonl --table 5", dir_)).status, 2);
}

// `eto model set` changes a file's inference settings and nothing else.
TEST_F(Cli, ModelSetThresholds) {
  CliRun r = Eto(fmt::format("model init --network tiny --out {0}/m.etow", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  r = Eto(fmt::format("model set {0}/m.etow --set fine_threshold=0.3 --out {0}/t.etow", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  model::EtoNetwork a = model::LoadWeights(dir_ + "/m.etow"),
                    b = model::LoadWeights(dir_ + "/t.etow");
  EXPECT_FLOAT_EQ(b->config().fine_threshold, 0.3f);
  EXPECT_FLOAT_EQ(b->config().coarse_threshold, a->config().coarse_threshold);
  const auto pb = b->named_parameters();
  for (const auto& p : a->named_parameters()) EXPECT_TRUE(torch::equal(p.value(), pb[p.key()]));
  EXPECT_FALSE(b->config().seg_verify);
  r = Eto(fmt::format("model set {0}/t.etow --set seg_verify=1", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(model::LoadWeights(dir_ + "/t.etow")->config().seg_verify);
  EXPECT_FLOAT_EQ(model::LoadWeights(dir_ + "/t.etow")->config().fine_threshold, 0.3f);
  r = Eto(fmt::format("model set {0}/m.etow --set coarse_threshold=1.5", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  r = Eto(fmt::format("model set {0}/m.etow", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
}

// `eto model graft` takes the named modules' tensors from the donor and the rest from the base.
TEST_F(Cli, ModelGraft) {
  ASSERT_EQ(Eto(fmt::format("model init --network tiny --seed 1 --out {0}/a.etow", dir_)).status,
            0);
  ASSERT_EQ(Eto(fmt::format("model init --network tiny --seed 2 --out {0}/b.etow", dir_)).status,
            0);
  CliRun r =
      Eto(fmt::format("model graft {0}/a.etow --from {0}/b.etow --modules "
                      "segmentation,decoder -o {0}/g.etow",
                      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  model::EtoNetwork a = model::LoadWeights(dir_ + "/a.etow"),
                    b = model::LoadWeights(dir_ + "/b.etow");
  nlohmann::json meta;
  model::EtoNetwork g = model::LoadWeights(dir_ + "/g.etow", &meta);
  EXPECT_EQ(meta["grafted"]["modules"], nlohmann::json({"segmentation", "decoder"}));
  const auto pa = a->named_parameters(), pb = b->named_parameters();
  int from_b = 0, from_a = 0;
  for (const auto& p : g->named_parameters()) {
    const bool grafted =
        p.key().rfind("segmentation.", 0) == 0 || p.key().rfind("decoder.", 0) == 0;
    EXPECT_TRUE(torch::equal(p.value(), grafted ? pb[p.key()] : pa[p.key()])) << p.key();
    (grafted ? from_b : from_a)++;
  }
  EXPECT_GT(from_b, 0);
  EXPECT_GT(from_a, 0);
  r = Eto(fmt::format(
      "model graft {0}/a.etow --from {0}/b.etow --modules segmentatio -o {0}/x.etow", dir_));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("is not a module"), std::string::npos) << r.output;
  ASSERT_EQ(Eto(fmt::format("model init --network small --out {0}/s.etow", dir_)).status, 0);
  r = Eto(fmt::format("model graft {0}/a.etow --from {0}/s.etow --modules decoder -o {0}/x.etow",
                      dir_));
  EXPECT_EQ(r.status, 2) << r.output;  // another architecture: shapes differ
}

TEST_F(Cli, EtoModelInitMatchAndBench) {
  CliRun r =
      Eto(fmt::format("model init --network tiny --variant full --seed 1 --out {0}/m.etow", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  r = Eto(fmt::format("model info {0}/m.etow", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("variant: full"), std::string::npos) << r.output;
  r =
      Eto(fmt::format("match {0}/a.png {0}/b.png --method eto --model {0}/m.etow "
                      "--set coarse_threshold=0 --set fine_threshold=0 --out {0}/e.json",
                      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/e.json", "json"));
  EXPECT_EQ(j["method"], "eto");
  EXPECT_GT(j["num_matches"].get<int>(), 0);
  // The evaluation harness runs the network too.
  std::string line = "a.png b.png";
  for (int i = 0; i < 9; ++i) line += fmt::format(" {}", H_.val[i]);
  WriteFileAtomic(dir_ + "/pairs.txt", line + " synth\n");
  r =
      Eto(fmt::format("eval homography --pairs {0}/pairs.txt --method eto --model {0}/m.etow "
                      "--set coarse_threshold=0 -q --json {0}/h.json",
                      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(nlohmann::json::parse(ReadFile(dir_ + "/h.json", "json"))["method"], "eto");
  // Batch matching with the network (backbone features cached per image).
  r =
      Eto(fmt::format("match-pairs --images {0} --exhaustive --method eto --model {0}/m.etow "
                      "--set coarse_threshold=0 --out {0}/e.db",
                      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("1 pairs (2 images): 1 matched now"), std::string::npos) << r.output;
  // Without --method and --model: eto with the model that ships in the repository.
  r = Eto(fmt::format("match {0}/a.png {0}/b.png --out {0}/shipped.json", dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(nlohmann::json::parse(ReadFile(dir_ + "/shipped.json", "json"))["method"], "eto");
  // An installed eto (bin/eto beside share/eto/NAME) uses the installed model.
  const std::string installed_model = dir_ + "/prefix/share/eto/" + ShippedModelName();
  std::filesystem::create_directories(dir_ + "/prefix/bin");
  std::filesystem::create_directories(dir_ + "/prefix/share/eto");
  std::filesystem::copy_file(ETO_CLI_PATH, dir_ + "/prefix/bin/eto");
  std::filesystem::permissions(dir_ + "/prefix/bin/eto", std::filesystem::perms::owner_all);
  WriteFileAtomic(installed_model, "not a model");
  const CliRun installed = testing::RunShell(
      fmt::format("{0}/prefix/bin/eto match {0}/a.png {0}/b.png --method eto 2>&1", dir_));
  EXPECT_EQ(installed.status, 2) << installed.output;
  EXPECT_NE(installed.output.find(installed_model), std::string::npos) << installed.output;
  // A missing or broken model file: a clear message.
  r = Eto(fmt::format("match {0}/a.png {0}/b.png --method eto --model {0}/none.etow", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("none.etow"), std::string::npos) << r.output;
  WriteFileAtomic(dir_ + "/bad.etow", "nope");
  r = Eto(fmt::format("match {0}/a.png {0}/b.png --method eto --model {0}/bad.etow", dir_));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("signature ETOWGHT"), std::string::npos) << r.output;

  r =
      Eto(fmt::format("bench --size 128x96 --network tiny --variants full,base8-basic --iters 1 "
                      "--warmup 0 --json {0}/b.json",
                      dir_));
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json b = nlohmann::json::parse(ReadFile(dir_ + "/b.json", "json"));
  EXPECT_EQ(b["size"], "128x96");
  EXPECT_EQ(b["dtype"], "f32");
  ASSERT_EQ(b["variants"].size(), 2u);
  EXPECT_EQ(b["variants"][1]["name"], "base8-basic");
  for (const auto& v : b["variants"]) {
    EXPECT_GT(v["median_ms"].get<double>(), 0.0);
    EXPECT_GT(v["params"].get<int64_t>(), 0);
    EXPECT_GT(v["gflops"].get<double>(), 0.0);
    EXPECT_TRUE(v["stages"].contains("backbone"));
  }
  EXPECT_TRUE(b["variants"][0]["stages"].contains("segmentation"));
}

// A 12000 x 9000 photograph is matched within bounded memory: the max-side policy shrinks it
// right after decoding (the decoded 8-bit image itself is the peak).
TEST_F(Cli, HugeImageIsMatchedWithinBoundedMemory) {
  cv::Mat huge;
  cv::resize(testing::MakeTexturedImage({1200, 900}, 8), huge, {12000, 9000}, 0, 0,
             cv::INTER_LINEAR);
  ASSERT_TRUE(cv::imwrite(dir_ + "/huge.jpg", huge, {cv::IMWRITE_JPEG_QUALITY, 80}));
  huge.release();
  const auto r = testing::RunEtoMeasured(
      fmt::format("--threads 1 match {0}/huge.jpg {0}/a.png --method orb --out {0}/h.json", dir_),
      "OPENCV_IO_MAX_IMAGE_PIXELS=1073741824");
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ + "/h.json", "json"));
  EXPECT_EQ(j["size0"][0], 12000);
  EXPECT_GT(j["num_matches"].get<int>(), 0);
  // 12000 x 9000 x 3 bytes = 324 MB decoded; the rest (1600-px working copy, features) is small.
  const double peak_mb = r.peak_rss_kb / 1024.0;
  RecordProperty("peak_rss_mb", static_cast<int>(peak_mb));
  EXPECT_LT(peak_mb, 1200.0);
  // Keypoints of the huge image are in its own pixels.
  for (const auto& m : j["matches"]) ASSERT_LE(m[0].get<double>(), 12000 - 0.5);
}

}  // namespace
}  // namespace eto
