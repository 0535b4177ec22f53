// eto train --config FILE --out DIR [--resume] [--stop-after N]
// eto export CHECKPOINT --out FILE
// eto validate --config FILE --model FILE [--pairs N] (OpenCV build)
// eto pack-photos --photos DIR --out FILE.etop (OpenCV build)
// eto sample-pairs --config FILE --out DIR [--count N] [--first I] [--validation] (OpenCV build)
// eto render-rooms --photos DIR --out ROOT [--rooms N] [--validation] (OpenCV build)
#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <memory>

#include "eto/cli/commands.h"
#ifdef ETO_WITH_OPENCV
#include "eto/matching/settings.h"
#endif
#include "eto/model/weights.h"
#include "eto/train/trainer.h"
#include "eto/util/check.h"

namespace eto::cli {

namespace {

struct TrainArgs {
  std::string config, out;
  bool resume = false, quiet = false;
  int stop_after = 0;
  train::DistributedOptions distributed;
};

void RunTrain(const TrainArgs& a) {
  const train::TrainConfig config = train::LoadTrainConfig(a.config);
  const train::TrainSummary s =
      train::Train(config, a.out, a.resume, !a.quiet, a.stop_after, a.distributed);
  fmt::print(
      "trained to step {} of {} in {:.0f} s; last loss {:.4f}; checkpoint in {}/checkpoint\n",
      s.steps_done, config.steps, s.seconds, s.last_loss, a.out);
  if (!s.last_validation.is_null()) fmt::print("validation: {}\n", s.last_validation.dump());
}

}  // namespace

void AddTrainCommand(CLI::App& app) {
  auto a = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand("train", "Train the ETO network from a recipe");
  cmd->add_option("--config,-c", a->config, "recipe (JSON), e.g. recipes/cpu-coarse.json")
      ->required();
  cmd->add_option("--out,-o", a->out, "output folder: log, checkpoints, best model")->required();
  cmd->add_flag("--resume", a->resume, "continue from OUT/checkpoint exactly where it stopped");
  cmd->add_option("--stop-after", a->stop_after,
                  "stop (with a checkpoint) after this many steps of this run");
  cmd->add_flag("--quiet,-q", a->quiet, "no progress bar");
  cmd->add_option("--world-size", a->distributed.world_size,
                  "data-parallel processes (each launched with its own --rank and --out)")
      ->capture_default_str();
  cmd->add_option("--rank", a->distributed.rank, "this process's rank in [0, world-size)")
      ->capture_default_str();
  cmd->add_option("--master-addr", a->distributed.master_addr, "rank 0's address")
      ->capture_default_str();
  cmd->add_option("--master-port", a->distributed.master_port, "rendezvous port on rank 0")
      ->capture_default_str();
  cmd->callback([a] { RunTrain(*a); });

  auto e = std::make_shared<std::pair<std::string, std::string>>();
  CLI::App* ex = app.add_subcommand("export", "Write a checkpoint's inference weights file");
  ex->add_option("checkpoint", e->first, "checkpoint folder, or a training output folder")
      ->required();
  ex->add_option("--out,-o", e->second, "weights file to write")->required();
  ex->callback([e] {
    train::ExportCheckpoint(e->first, e->second);
    fmt::print("wrote {}\n", e->second);
  });

#ifdef ETO_WITH_OPENCV
  // The training run's validation, on as many held-apart pairs as asked: to compare
  // checkpoints on more pairs than a run validates with, never on evaluation pairs.
  struct ValidateArgs {
    std::string config, model;
    int pairs = 0;
    double foreground = 0;
    uint64_t seed = train::kValidationSeed;
    std::vector<std::string> sets;
  };
  auto v = std::make_shared<ValidateArgs>();
  CLI::App* va = app.add_subcommand(
      "validate", "Validate a weights file as a recipe's training run does (held-apart photos)");
  va->add_option("--config,-c", v->config, "the recipe (photos, pair size, validation split)")
      ->required();
  va->add_option("--model,-m", v->model, "weights file to validate")->required();
  va->add_option("--pairs", v->pairs, "validation pairs (default: the recipe's validation_pairs)")
      ->check(CLI::Range(1, 100000));
  va->add_option("--foreground", v->foreground,
                 "share of pairs with a moving foreground layer (the recipe's foreground sizes; "
                 "default 0: the training run's single-homography pairs)")
      ->check(CLI::Range(0.0, 1.0));
  va->add_option("--seed", v->seed,
                 "the pairs' draw (default: the one every training run validates on); another "
                 "seed gives other pairs from the same held-apart photos, e.g. a tuning set")
      ->capture_default_str();
  // Thresholds and alignment settings are chosen on validation pairs like these, never on
  // evaluation pairs.
  va->add_option("--set", v->sets,
                 "KEY=VALUE: coarse_threshold, fine_threshold, peak_radius, seg_verify, align "
                 "(false: the network's own targets) and align.* as in `eto match --help-all`; "
                 "repeatable")
      ->allow_extra_args(false);
  va->callback([v] {
    train::TrainConfig c = train::LoadTrainConfig(v->config);
    if (v->pairs > 0) c.validation_pairs = v->pairs;
    MatcherOptions o;
    for (const auto& assignment : v->sets) {
      const std::string key = model::SplitAssignment(assignment).first;
      const bool used =
          model::IsInferenceSetting(key) || key == "align" || key.rfind("align.", 0) == 0;
      ETO_REQUIRE(used, "validate: '{}' is not a setting validation uses: {}, align, align.*", key,
                  model::InferenceSettingNames());
      ApplyMatcherSetting(o, assignment);
    }
    o.alignment.Check();
    model::EtoNetwork net = model::LoadWeights(v->model);
    net->Apply(o.inference);
    net->to(torch::Device(c.device));
    const data::PhotoCollection photos(c.photos, net->config().in_channels, c.cache_side,
                                       c.validation_every);
    fmt::print("{}\n", train::Validate(net, photos, c, v->foreground,
                                       o.align_patches ? &o.alignment : nullptr, v->seed)
                           .dump());
  });
#endif
}

}  // namespace eto::cli

#ifdef ETO_WITH_OPENCV
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "eto/data/ground_truth.h"
#include "eto/data/room_scenes.h"
#include "eto/image/image.h"
#include "eto/util/progress.h"
#include "eto/util/fs.h"

namespace eto::cli {

namespace {

// A [C, H, W] uint8 tensor (RGB or gray) as an OpenCV BGR / gray image (a copy).
cv::Mat ToMat(const torch::Tensor& chw) {
  const torch::Tensor t = chw.permute({1, 2, 0}).contiguous();
  cv::Mat image(static_cast<int>(t.size(0)), static_cast<int>(t.size(1)),
                CV_8UC(static_cast<int>(t.size(2))), t.data_ptr());
  cv::Mat out;
  if (image.channels() == 3)
    cv::cvtColor(image, out, cv::COLOR_RGB2BGR);
  else
    out = image.clone();
  return out;
}

// The first image of a [B, C, H, W] batch in [0, 1] as an 8-bit OpenCV image.
cv::Mat PairImage(const torch::Tensor& images) {
  return ToMat(images[0].mul(255).round().to(torch::kUInt8));
}

}  // namespace

// eto pack-photos --photos DIR --out FILE.etop [--channels 3] [--cache-side 480]
//                 [--validation-every 20]
void AddPackPhotosCommand(CLI::App& app) {
  struct Args {
    std::string photos, out, jpeg_dir;
    int channels = 3, cache_side = 480, validation_every = 20, jpeg_quality = 85;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "pack-photos",
      "Decode a folder of training photos into a photo pack (.etop: raw pixels and the "
      "training / validation split), the data source of the torch-only GPU build");
  cmd->add_option("--photos", a->photos, "folder of photos")->required();
  cmd->add_option("--out,-o", a->out, "pack to write (FILE.etop)");
  cmd->add_option("--jpeg-dir", a->jpeg_dir,
                  "instead, write the stored photos as DIR/train/*.jpg and DIR/validation/*.jpg "
                  "(compact, for carrying to a machine without OpenCV: see docs/GPU.md)");
  cmd->add_option("--jpeg-quality", a->jpeg_quality, "JPEG quality of --jpeg-dir")
      ->capture_default_str();
  cmd->add_option("--channels", a->channels, "3 (RGB) or 1 (gray): the network's input")
      ->capture_default_str();
  cmd->add_option("--cache-side", a->cache_side, "shorter side of the stored photos (px)")
      ->capture_default_str();
  cmd->add_option("--validation-every", a->validation_every,
                  "every n-th photo is held apart for validation")
      ->capture_default_str();
  cmd->callback([a] {
    ETO_REQUIRE(a->out.empty() != a->jpeg_dir.empty(),
                "give one of --out FILE.etop, --jpeg-dir DIR");
    ETO_REQUIRE(a->out.empty() || std::filesystem::path(a->out).extension() == ".etop",
                "--out must end in .etop, got '{}'", a->out);
    ETO_REQUIRE(a->jpeg_quality >= 10 && a->jpeg_quality <= 100, "--jpeg-quality in [10, 100]");
    const data::PhotoCollection photos(a->photos, a->channels, a->cache_side, a->validation_every);
    if (!a->out.empty()) {
      photos.SavePack(a->out);
      fmt::print("{} training and {} validation photos packed into {}\n", photos.train_size(),
                 photos.validation_size(), a->out);
      return;
    }
    size_t bytes = 0;
    for (const bool validation : {false, true}) {
      const std::string dir = a->jpeg_dir + (validation ? "/validation" : "/train");
      std::filesystem::create_directories(dir);
      const size_t n = validation ? photos.validation_size() : photos.train_size();
      for (size_t i = 0; i < n; ++i) {
        const cv::Mat image = ToMat(validation ? photos.validation(i) : photos.train(i));
        std::vector<uchar> jpg;
        cv::imencode(".jpg", image, jpg, {cv::IMWRITE_JPEG_QUALITY, a->jpeg_quality});
        WriteFileAtomic(fmt::format("{}/{:05d}.jpg", dir, i), std::string(jpg.begin(), jpg.end()));
        bytes += jpg.size();
      }
    }
    fmt::print("{} training and {} validation photos as JPEG in {} ({:.1f} MB)\n",
               photos.train_size(), photos.validation_size(), a->jpeg_dir, bytes / 1e6);
  });
}

namespace {

// A recipe's pairs as an evaluation set in ReadHomographyPairs' format (eto/data/pairs.h),
// group "synthetic": the images as 8-bit PNGs, x1 ~ H x0 in their pixels.
void WriteEvalPairs(const train::TrainConfig& c, const data::PhotoCollection& photos,
                    bool validation, int first, int count, const std::string& out) {
  const std::string list_path = out + "/pairs.txt";
  std::ofstream list(list_path);
  ETO_REQUIRE(list.good(), "could not write {}", list_path);
  list << "# image0 image1 H00 H01 H02 H10 H11 H12 H20 H21 H22 group (x1 ~ H x0, pixels)\n";
  for (int i = first; i < first + count; ++i) {
    const data::PairBatch b = data::MakePairs(photos, validation, {i}, c.seed, c.pairs);
    const std::string stem = fmt::format("pair_{:06d}", i);
    for (int k = 0; k < 2; ++k) {
      const cv::Mat image = PairImage(k == 0 ? b.image0 : b.image1);
      const std::string path = fmt::format("{}/{}_{}.png", out, stem, k);
      ETO_REQUIRE(cv::imwrite(path, image), "could not write {}", path);
    }
    const auto H = b.H[0].to(torch::kDouble).contiguous();
    list << fmt::format("{0}_0.png {0}_1.png", stem);
    for (int k = 0; k < 9; ++k) list << fmt::format(" {:.10g}", H.data_ptr<double>()[k]);
    list << " synthetic\n";
  }
  ETO_REQUIRE(list.good(), "could not write {}", list_path);
  fmt::print("wrote {} pairs and {}\n", count, list_path);
}

}  // namespace

// The pairs a recipe trains on (or validates with), drawn side by side with the ground
// truth of a sparse grid of points: to see what a recipe's ranges and layers produce.
void AddSamplePairsCommand(CLI::App& app) {
  struct Args {
    std::string config, out;
    int count = 8, first = 0, step = 24;
    bool validation = false, eval_list = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "sample-pairs",
      "Write a recipe's synthetic training pairs as PNGs (image 0 | image 1, ground-truth "
      "lines: green background, magenta foreground layer)");
  cmd->add_option("--config,-c", a->config, "the recipe")->required();
  cmd->add_option("--out,-o", a->out, "folder to write pair_NNNNNN.png into")->required();
  cmd->add_option("--count,-n", a->count, "pairs to write")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  cmd->add_option("--first", a->first, "index of the first pair in the recipe's stream")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--grid", a->step, "spacing of the drawn ground-truth points (px)")
      ->capture_default_str()
      ->check(CLI::Range(4, 1000));
  cmd->add_flag("--validation", a->validation, "pairs from the held-apart photos instead");
  cmd->add_flag("--eval-list", a->eval_list,
                "write an evaluation set instead: pair_NNNNNN_0.png / _1.png and pairs.txt "
                "with each true homography, for `eto eval homography --pairs OUT/pairs.txt` "
                "(the recipe's foreground layer is left out: its pixels follow no one homography)");
  cmd->callback([a] {
    train::TrainConfig c = train::LoadTrainConfig(a->config);
    const data::PhotoCollection photos(c.photos, c.pairs.in_channels, c.cache_side,
                                       c.validation_every);
    std::filesystem::create_directories(a->out);
    if (a->eval_list) {
      c.pairs.foreground.probability = 0;
      WriteEvalPairs(c, photos, a->validation, a->first, a->count, a->out);
      return;
    }
    const int w = c.pairs.width, h = c.pairs.height;
    for (int i = a->first; i < a->first + a->count; ++i) {
      const data::PairBatch b = data::MakePairs(photos, a->validation, {i}, c.seed, c.pairs);
      const std::unique_ptr<data::GroundTruth> gt = data::PairGroundTruth(b);
      std::vector<float> pts;
      for (int y = a->step / 2; y < h; y += a->step)
        for (int x = a->step / 2; x < w; x += a->step) pts.insert(pts.end(), {float(x), float(y)});
      const auto p = torch::from_blob(pts.data(), {1, (long)pts.size() / 2, 2}, torch::kFloat);
      const auto [q, valid] = gt->Map(p);
      cv::Mat canvas;
      cv::hconcat(PairImage(b.image0), PairImage(b.image1), canvas);
      if (canvas.channels() == 1) cv::cvtColor(canvas, canvas, cv::COLOR_GRAY2BGR);
      for (int64_t k = 0; k < p.size(1); ++k) {
        if (!valid[0][k].item<bool>()) continue;
        const cv::Point2f p0(pts[2 * k], pts[2 * k + 1]);
        const cv::Point2f p1(q[0][k][0].item<float>() + w, q[0][k][1].item<float>());
        const bool fg =
            b.mask0.defined() &&
            b.mask0[0][static_cast<int>(p0.y)][static_cast<int>(p0.x)].item<float>() > 0.5f;
        const cv::Scalar colour = fg ? cv::Scalar(255, 0, 255) : cv::Scalar(0, 200, 0);
        cv::line(canvas, p0, p1, colour, 1, cv::LINE_AA);
        cv::circle(canvas, p0, 2, colour, -1, cv::LINE_AA);
        cv::circle(canvas, p1, 2, colour, -1, cv::LINE_AA);
      }
      const std::string path = fmt::format("{}/pair_{:06d}.png", a->out, i);
      ETO_REQUIRE(cv::imwrite(path, canvas), "could not write {}", path);
    }
    fmt::print("wrote {} pairs to {}\n", a->count, a->out);
  });
}

// Generated rooms with depth and poses (eto/data/room_scenes.h): training pairs with 3D
// geometry for `depth_pairs`, or a held-apart pose evaluation set.
void AddRenderRoomsCommand(CLI::App& app) {
  struct Args {
    std::string photos, out, size = "640x480";
    int64_t rooms = 100, first = 0;
    int cache_side = 560, validation_every = 20;
    bool validation = false;
    data::RoomOptions room;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "render-rooms",
      "Render box-shaped rooms textured with photos, with depth and camera poses, in ScanNet's "
      "layout: OUT/pairs.txt trains (depth_pairs, depth_layout scannet), OUT/pairs_with_gt.txt "
      "evaluates (eto eval pose); each room folder is also a COLMAP scene (sparse/, pairs.txt: "
      "eto eval pose --scenes)");
  cmd->add_option("--photos", a->photos, "folder of photos to texture the rooms with")->required();
  cmd->add_option("--out,-o", a->out, "folder to write the rooms and pair lists into")->required();
  cmd->add_option("--rooms,-n", a->rooms, "rooms to render")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{1}, int64_t{1000000}));
  cmd->add_option("--first", a->first,
                  "index of the first room (rooms are drawn by seed and index)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--validation", a->validation,
                "texture with the photos training holds apart (every --validation-every-th) "
                "instead of the training ones: an evaluation set");
  cmd->add_option("--validation-every", a->validation_every,
                  "every n-th photo is held apart, as in the training recipes")
      ->capture_default_str();
  cmd->add_option("--cache-side", a->cache_side, "shorter side the photos are loaded at (px)")
      ->capture_default_str();
  cmd->add_option("--size", a->size, "view size WxH")->capture_default_str();
  cmd->add_option("--views", a->room.views, "views per room")->capture_default_str();
  cmd->add_option("--pairs-per-room", a->room.pairs_per_room, "at most this many pairs a room")
      ->capture_default_str();
  cmd->add_option("--min-overlap", a->room.min_overlap, "least covisible share of a kept pair")
      ->capture_default_str();
  cmd->add_option("--max-overlap", a->room.max_overlap, "largest covisible share of a kept pair")
      ->capture_default_str();
  cmd->add_option("--boxes-min", a->room.boxes_min, "fewest boxes in a room (clutter)")
      ->capture_default_str();
  cmd->add_option("--boxes-max", a->room.boxes_max, "most boxes in a room (at most 50)")
      ->capture_default_str();
  cmd->add_option("--box-min", a->room.box_min, "shortest box side, metres (> 0.05)")
      ->capture_default_str();
  cmd->add_option("--box-max", a->room.box_max, "longest box side, metres")->capture_default_str();
  cmd->add_option("--plain-share", a->room.plain_share,
                  "share of faces textured with a blurred, faded photo (blank walls)")
      ->capture_default_str();
  cmd->add_option(
         "--defocus-max", a->room.defocus_max,
         "camera degradation: each view defocused by a Gaussian of sigma drawn in [0, this] px")
      ->capture_default_str();
  cmd->add_option(
         "--motion-blur-max", a->room.motion_blur_max,
         "camera degradation: each view blurred along a random direction over [0, this] px")
      ->capture_default_str();
  cmd->add_option(
         "--noise-max", a->room.noise_max,
         "camera degradation: Gaussian pixel noise of deviation drawn in [0, this] (0-255 scale)")
      ->capture_default_str();
  cmd->add_option("--seed", a->room.seed, "seed of the rooms")->capture_default_str();
  cmd->callback([a] {
    const ResizeOptions size = ResizeOptions::Parse(a->size);
    ETO_REQUIRE(size.mode == ResizeOptions::Mode::kFixed, "--size must be WxH, got '{}'", a->size);
    a->room.width = size.width;
    a->room.height = size.height;
    a->room.Check();
    const data::PhotoCollection collection(a->photos, 3, a->cache_side, a->validation_every);
    const size_t n = a->validation ? collection.validation_size() : collection.train_size();
    ETO_REQUIRE(n > 0, "'{}' has no {} photos", a->photos,
                a->validation ? "validation" : "training");
    std::vector<cv::Mat> photos;
    for (size_t i = 0; i < n; ++i)
      photos.push_back(ToMat(a->validation ? collection.validation(i) : collection.train(i)));
    std::filesystem::create_directories(a->out);
    ProgressBar bar(static_cast<size_t>(a->rooms), "render rooms");
    const int pairs = data::WriteRooms(
        photos, a->out, a->first, a->rooms, a->room,
        [&](int64_t done, int so_far) { bar.Update(done, fmt::format("{} pairs", so_far)); });
    bar.Finish();
    fmt::print(
        "wrote {} rooms, {} pairs: {}/pairs.txt (training), {}/pairs_with_gt.txt "
        "(eto eval pose)\n",
        a->rooms, pairs, a->out, a->out);
  });
}

}  // namespace eto::cli
#endif
