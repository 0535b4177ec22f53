// The `eto._eto` extension: the C++ matcher for Python (python/eto/__init__.py wraps it).
// Images come in as numpy arrays (H x W uint8 or float32 in [0, 1], H x W x 3 RGB uint8) or
// paths; matches go out as numpy arrays. The GIL is released while matching.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "eto/batch/colmap_export.h"
#include "eto/batch/match_database.h"
#include "eto/batch/match_pairs.h"
#include "eto/batch/pair_list.h"
#include "eto/io/image_io.h"
#include "eto/matching/factory.h"
#include "eto/matching/settings.h"
#include "eto/util/check.h"
#include "eto/util/runtime.h"
#include "eto/util/timer.h"

namespace py = pybind11;

namespace eto {
namespace {

// The CPU threads of every match (0: one per core). OpenMP keeps its thread count per calling
// thread, so each match sets it on the thread it runs on: two Python threads matching at once
// then use `threads` each instead of one per core each (which would oversubscribe the cores).
int g_threads = 0;

// A numpy image as the cv::Mat the C++ matcher takes (BGR order for colour, as LoadImage
// gives), copied so that it outlives the array.
cv::Mat ImageFromArray(const py::array& array) {
  const py::buffer_info b = array.request();
  ETO_REQUIRE(b.ndim == 2 || (b.ndim == 3 && (b.shape[2] == 3 || b.shape[2] == 1)),
              "an image array must be H x W (gray) or H x W x 3 (RGB), got shape {}", [&] {
                std::string s = "(";
                for (ssize_t i = 0; i < b.ndim; ++i)
                  s += (i ? ", " : "") + std::to_string(b.shape[i]);
                return s + ")";
              }());
  ETO_REQUIRE(b.shape[0] > 0 && b.shape[1] > 0, "the image array is empty");
  ETO_REQUIRE(b.shape[0] < (1 << 20) && b.shape[1] < (1 << 20), "the image array is too large");
  int depth = -1;
  if (b.format == py::format_descriptor<uint8_t>::format()) depth = CV_8U;
  if (b.format == py::format_descriptor<float>::format()) depth = CV_32F;
  ETO_REQUIRE(depth >= 0, "image arrays must be uint8 or float32 (in [0, 1]), got dtype '{}'",
              std::string(py::str(array.dtype())));
  const int channels = b.ndim == 3 ? static_cast<int>(b.shape[2]) : 1;
  // Any strides: copy into a contiguous array first.
  const py::array contiguous = py::array::ensure(array, py::array::c_style | py::array::forcecast);
  const py::buffer_info c = contiguous.request();
  const cv::Mat view(static_cast<int>(c.shape[0]), static_cast<int>(c.shape[1]),
                     CV_MAKETYPE(depth, channels), c.ptr);
  cv::Mat image;
  if (channels == 3) {
    cv::cvtColor(view, image, cv::COLOR_RGB2BGR);
  } else {
    image = view.clone();
  }
  if (depth == CV_32F) {
    double lo = 0, hi = 0;
    cv::minMaxLoc(image.reshape(1), &lo, &hi);
    ETO_REQUIRE(lo >= 0.0 && hi <= 1.0 && std::isfinite(lo) && std::isfinite(hi),
                "float32 images must hold values in [0, 1], got [{}, {}]", lo, hi);
    image.convertTo(image, CV_8U, 255.0);
  }
  return image;
}

cv::Mat ImageFrom(const py::object& image) {
  if (py::isinstance<py::str>(image) || py::hasattr(image, "__fspath__"))
    return LoadImage(py::str(py::module_::import("os").attr("fspath")(image)));
  ETO_REQUIRE(py::isinstance<py::array>(image), "an image is a path or a numpy array, got {}",
              std::string(py::str(image.get_type().attr("__name__"))));
  return ImageFromArray(image.cast<py::array>());
}

py::dict ResultDict(const Matches& m, const cv::Size& s0, const cv::Size& s1, double ms) {
  const auto n = static_cast<ssize_t>(m.size());
  py::array_t<float> k0({n, ssize_t{2}}), k1({n, ssize_t{2}}), conf(n);
  auto a0 = k0.mutable_unchecked<2>();
  auto a1 = k1.mutable_unchecked<2>();
  auto c = conf.mutable_unchecked<1>();
  for (ssize_t i = 0; i < n; ++i) {
    a0(i, 0) = m.keypoints0[i].x;
    a0(i, 1) = m.keypoints0[i].y;
    a1(i, 0) = m.keypoints1[i].x;
    a1(i, 1) = m.keypoints1[i].y;
    c(i) = m.confidence[i];
  }
  py::dict d;
  d["keypoints0"] = k0;
  d["keypoints1"] = k1;
  d["confidence"] = conf;
  d["size0"] = py::make_tuple(s0.width, s0.height);
  d["size1"] = py::make_tuple(s1.width, s1.height);
  d["match_ms"] = ms;
  return d;
}

class PyMatcher {
 public:
  PyMatcher(const std::string& method, const std::string& preset, const std::string& model,
            const std::string& device, const std::vector<std::string>& settings) {
    MatcherOptions o = MatcherOptions::FromPreset(preset);
    o.method = method;
    if (!model.empty()) o.model_path = model;
    o.device = device;
    for (const auto& s : settings) ApplyMatcherSetting(o, s);
    o.Check();
    matcher_ = CreateMatcher(o);
  }

  py::dict Match(const py::object& image0, const py::object& image1) {
    const cv::Mat a = ImageFrom(image0), b = ImageFrom(image1);
    Matches m;
    double ms = 0;
    {
      py::gil_scoped_release release;
      SetNumThreads(g_threads);
      Timer timer;
      m = matcher_->Match(a, b);
      ms = timer.ElapsedMs();
    }
    return ResultDict(m, a.size(), b.size(), ms);
  }

  std::string Name() const { return matcher_->Name(); }
  py::dict Settings() const {
    py::dict d;
    for (const MatcherSetting& s : MatcherSettings())
      d[py::str(s.key)] = s.get(matcher_->options());
    return d;
  }

  Matcher& matcher() { return *matcher_; }

 private:
  std::unique_ptr<Matcher> matcher_;
};

py::dict MatchPairs(PyMatcher& matcher, const std::string& images_dir, const py::object& pairs,
                    const std::string& out_db, bool force, bool colmap, bool progress,
                    int max_keypoints, const std::string& tracks, int workers) {
  batch::CheckBatchOptions(matcher.matcher().options());
  ETO_REQUIRE(workers >= 0, "workers must be >= 0 (0: match-pairs' own), got {}", workers);
  batch::ColmapOptions export_options;
  export_options.max_keypoints = max_keypoints;
  export_options.tracks = batch::ParseTracks(tracks);
  export_options.Check();
  const auto names = ListImages(images_dir);
  std::vector<batch::ImagePair> list;
  if (py::isinstance<py::str>(pairs)) {
    const std::string p = pairs.cast<std::string>();
    list = p == "exhaustive" ? batch::ExhaustivePairs(names) : batch::ReadPairList(p, names);
  } else if (py::isinstance<py::int_>(pairs)) {
    list = batch::SequentialPairs(names, pairs.cast<int>());
  } else {
    for (const auto& item : pairs) {
      const auto t = item.cast<std::pair<std::string, std::string>>();
      list.push_back({t.first, t.second});
    }
  }
  batch::MatchPairsSummary s;
  std::optional<batch::ColmapSummary> tables;
  {
    py::gil_scoped_release release;
    SetNumThreads(g_threads);
    batch::MatchDatabase db(out_db, force);
    db.CheckMatcher(batch::MatcherSignature(matcher.matcher().options()));
    batch::MatchPairsOptions run;
    run.images_dir = images_dir;
    run.progress = progress;
    if (workers > 0) run.workers = workers;
    s = batch::MatchPairs(matcher.matcher(), list, db, run);
    if (colmap) tables = batch::WriteColmapTables(db, export_options);
  }
  py::dict d;
  d["requested"] = s.requested;
  d["matched"] = s.matched;
  d["skipped"] = s.skipped;
  d["matches"] = s.matches;
  d["seconds"] = s.seconds;
  if (tables) {
    py::dict t;
    t["images"] = tables->images;
    t["keypoints"] = tables->keypoints;
    t["pairs"] = tables->pairs;
    t["verified_pairs"] = tables->verified_pairs;
    t["verified_matches"] = tables->verified_matches;
    t["tracks"] = tables->tracks.tracks;
    t["inconsistent_tracks"] = tables->tracks.inconsistent;
    t["split_matches"] = tables->split_matches;
    t["max_pair_matches"] = tables->max_pair_matches;
    t["capped_matches"] = tables->capped_matches;
    d["colmap"] = t;
  }
  return d;
}

// Points N x 2 (float32) as a vector of cv::Point2f.
std::vector<cv::Point2f> PointsFrom(
    const py::array_t<float, py::array::c_style | py::array::forcecast>& a) {
  ETO_REQUIRE(a.ndim() == 2 && a.shape(1) == 2, "points must be an N x 2 array");
  std::vector<cv::Point2f> out(static_cast<size_t>(a.shape(0)));
  const auto r = a.unchecked<2>();
  for (ssize_t i = 0; i < a.shape(0); ++i) out[i] = {r(i, 0), r(i, 1)};
  return out;
}

// The stored pairs of a database: [(name0, name1, keypoints0, keypoints1, confidence)].
py::list ReadDatabase(const std::string& path) {
  batch::MatchDatabase db(path);
  py::list out;
  db.ForEachPair([&](const batch::ImagePair& p, const Matches& m) {
    py::dict r = ResultDict(m, {}, {}, 0.0);
    out.append(py::make_tuple(p.name0, p.name1, r["keypoints0"], r["keypoints1"], r["confidence"]));
  });
  return out;
}

}  // namespace
}  // namespace eto

PYBIND11_MODULE(_eto, m) {
  using namespace eto;
  m.doc() = "eto's C++ matcher (use the eto package, not this module)";
  // As the eto program does: one thread per core, glibc's allocator tuned for large tensors.
  InitRuntime(0);
  py::register_exception<InvalidInput>(m, "InvalidInput", PyExc_ValueError);
  py::class_<PyMatcher>(m, "Matcher")
      .def(py::init<std::string, std::string, std::string, std::string, std::vector<std::string>>())
      .def("match", &PyMatcher::Match)
      .def_property_readonly("name", &PyMatcher::Name)
      .def("settings", &PyMatcher::Settings);
  m.def("load_image", [](const std::string& path) {
    const cv::Mat bgr = ToUint8(LoadImage(path));
    cv::Mat rgb;
    if (bgr.channels() == 3)
      cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    else if (bgr.channels() == 4)
      cv::cvtColor(bgr, rgb, cv::COLOR_BGRA2RGB);
    else
      rgb = bgr;
    const std::vector<ssize_t> shape = rgb.channels() == 1
                                           ? std::vector<ssize_t>{rgb.rows, rgb.cols}
                                           : std::vector<ssize_t>{rgb.rows, rgb.cols, 3};
    py::array_t<uint8_t> out(shape);
    std::memcpy(out.mutable_data(), rgb.data, rgb.total() * rgb.elemSize());
    return out;
  });
  m.def("methods", [] { return MatcherNames(); });
  m.def("method_description", &MatcherDescription);
  m.def("presets", [] {
    std::vector<std::pair<std::string, std::string>> out;
    for (const auto& p : MatcherPresets()) out.emplace_back(p.name, p.summary);
    return out;
  });
  m.def("setting_keys", [] {
    std::vector<std::pair<std::string, std::string>> out;
    for (const auto& s : MatcherSettings()) out.emplace_back(s.key, s.help);
    return out;
  });
  m.def("default_model_path", &DefaultModelPath);
  m.def("shipped_model_name", &ShippedModelName);
  m.def("set_threads", [](int threads) {
    g_threads = std::clamp(threads, 0, AvailableCores());
    SetNumThreads(g_threads);
  });
  m.def("set_thread_adaptation", &SetThreadAdaptation);
  m.def("match_pairs", &MatchPairs);
  m.def("batch_settings", &batch::BatchSettings);
  // The COLMAP export's keypoint merging and one-to-one selection, for eto.hloc.
  py::class_<batch::KeypointMerger>(m, "KeypointMerger")
      .def(py::init<double>())
      .def("add",
           [](batch::KeypointMerger& merger,
              const py::array_t<float, py::array::c_style | py::array::forcecast>& points) {
             const auto p = PointsFrom(points);
             py::array_t<uint32_t> ids(static_cast<ssize_t>(p.size()));
             auto out = ids.mutable_unchecked<1>();
             for (size_t i = 0; i < p.size(); ++i) out(i) = merger.Add(p[i]);
             return ids;
           })
      .def("keypoints", [](const batch::KeypointMerger& merger) {
        const auto& k = merger.keypoints();
        py::array_t<float> out({static_cast<ssize_t>(k.size()), ssize_t{2}});
        auto a = out.mutable_unchecked<2>();
        for (size_t i = 0; i < k.size(); ++i) {
          a(i, 0) = k[i].x;
          a(i, 1) = k[i].y;
        }
        return out;
      });
  m.def("one_to_one", [](const std::vector<float>& confidence, const std::vector<uint32_t>& ids0,
                         const std::vector<uint32_t>& ids1) {
    return batch::OneToOneIndices(confidence, ids0, ids1);
  });
  m.def("read_database", &ReadDatabase);
  m.attr("__version__") = ETO_VERSION;
}
