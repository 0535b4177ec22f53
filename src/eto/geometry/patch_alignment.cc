#include "eto/geometry/patch_alignment.h"

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <optional>

#include "eto/util/check.h"

namespace eto {

void PatchAlignmentOptions::Check() const {
  ETO_REQUIRE(radius >= 1 && radius <= 16, "patch alignment: radius in [1, 16], got {}", radius);
  ETO_REQUIRE(iterations >= 1 && iterations <= 50, "patch alignment: iterations in [1, 50], got {}",
              iterations);
  ETO_REQUIRE(max_shift_px > 0 && blur_sigma >= 0 && min_texture >= 0 && min_contrast >= 0 &&
                  min_zncc <= 1,
              "patch alignment: need max_shift_px > 0, blur_sigma >= 0, min_texture >= 0, "
              "min_contrast >= 0, min_zncc <= 1");
  ETO_REQUIRE(affine_damping >= 0 && max_affine_change > 0,
              "patch alignment: need affine_damping >= 0 and max_affine_change > 0, got {} and {}",
              affine_damping, max_affine_change);
}

namespace {

cv::Mat SmoothGray(const cv::Mat& image, double sigma) {
  ETO_REQUIRE(!image.empty() && (image.channels() == 1 || image.channels() == 3),
              "patch alignment: need a non-empty 1- or 3-channel image");
  cv::Mat gray, f;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else {
    gray = image;
  }
  // Intensities in [0, 1] whatever the depth (the flatness tests below are absolute).
  gray.convertTo(f, CV_32F, gray.depth() == CV_8U ? 1.0 / 255 : 1.0);
  if (sigma > 0) cv::GaussianBlur(f, f, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
  return f;
}

// Bilinear read of a CV_32F image at (x, y); the caller keeps (x, y) in [0, w-1] x [0, h-1].
inline float Sample(const cv::Mat& m, float x, float y) {
  const int x0 = std::min(static_cast<int>(x), m.cols - 2);
  const int y0 = std::min(static_cast<int>(y), m.rows - 2);
  const float ax = x - x0, ay = y - y0;
  const float* r0 = m.ptr<float>(y0) + x0;
  const float* r1 = m.ptr<float>(y0 + 1) + x0;
  return (1 - ay) * ((1 - ax) * r0[0] + ax * r0[1]) + ay * ((1 - ax) * r1[0] + ax * r1[1]);
}

inline bool Inside(const cv::Mat& m, float x, float y) {
  return x >= 0 && y >= 0 && x <= m.cols - 1 && y <= m.rows - 1;
}

// Zero-mean, unit-norm copy of v in place; false when v is (nearly) constant.
bool Normalise(std::vector<float>& v, double min_std) {
  double mean = 0;
  for (float x : v) mean += x;
  mean /= v.size();
  double norm = 0;
  for (float& x : v) {
    x -= static_cast<float>(mean);
    norm += static_cast<double>(x) * x;
  }
  norm = std::sqrt(norm);
  if (norm < min_std * std::sqrt(static_cast<double>(v.size()))) return false;
  for (float& x : v) x = static_cast<float>(x / norm);
  return true;
}

struct Aligner {
  const cv::Mat &g0, &g1, &gx1, &gy1;
  const PatchAlignmentOptions& o;
  std::vector<cv::Point2f> offsets;  // patch sample offsets u, row-major

  // Image 1's patch at p1 through J: samples, and gradients when gx / gy are given.
  bool Patch(const cv::Point2f& p1, const cv::Matx22f& J, std::vector<float>& s,
             std::vector<float>* gx, std::vector<float>* gy) const {
    for (size_t k = 0; k < offsets.size(); ++k) {
      const cv::Point2f u = offsets[k];
      const float x = p1.x + J(0, 0) * u.x + J(0, 1) * u.y;
      const float y = p1.y + J(1, 0) * u.x + J(1, 1) * u.y;
      if (!Inside(g1, x, y)) return false;
      s[k] = Sample(g1, x, y);
      if (gx) (*gx)[k] = Sample(gx1, x, y), (*gy)[k] = Sample(gy1, x, y);
    }
    return true;
  }

  // One match: where its target goes (`moved`) and the patches' correlation there, when the
  // patches could be compared (inside both images, image 0's patch not flat).
  struct Result {
    bool moved = false;
    cv::Point2f target;
    std::optional<double> zncc;
  };

  Result Align(const cv::Point2f& p0, const cv::Point2f& p1, const cv::Matx22f& J) const {
    Result r;
    const size_t n = offsets.size();
    std::vector<float> t(n), s(n), gx(n), gy(n);
    for (size_t k = 0; k < n; ++k) {
      const float x = p0.x + offsets[k].x, y = p0.y + offsets[k].y;
      if (!Inside(g0, x, y)) return r;
      t[k] = Sample(g0, x, y);
    }
    if (!Normalise(t, o.min_contrast)) return r;
    // Parameters: the target's shift d and, with estimate_affine, the local linear map A
    // (starting at J). One Gauss-Newton step solves the normal equations of the ZNCC residual
    // r = s^ - t^ with the patch normalisation held fixed: dr/dp = (row - mean row) / sigma,
    // rows [gx, gy] or [gx, gy, gx ux, gx uy, gy ux, gy uy].
    const int np = o.estimate_affine ? 6 : 2;
    cv::Point2f d(0, 0);
    cv::Matx22f A = J;
    for (int it = 0; it < o.iterations; ++it) {
      if (!Patch(p1 + d, A, s, &gx, &gy)) return r;
      double ms = 0;
      for (size_t k = 0; k < n; ++k) ms += s[k];
      ms /= n;
      double var = 0;
      for (size_t k = 0; k < n; ++k) var += (s[k] - ms) * (s[k] - ms);
      const double sigma = std::sqrt(var);
      if (sigma < o.min_contrast * std::sqrt(static_cast<double>(n))) {
        if (it == 0) r.zncc = 0.0;  // a textured patch against a flat one: no correlation
        return r;
      }
      double row[6], mean_row[6] = {0, 0, 0, 0, 0, 0};
      auto fill = [&](size_t k) {
        const double ux = offsets[k].x, uy = offsets[k].y;
        row[0] = gx[k], row[1] = gy[k];
        row[2] = gx[k] * ux, row[3] = gx[k] * uy, row[4] = gy[k] * ux, row[5] = gy[k] * uy;
      };
      for (size_t k = 0; k < n; ++k) {
        fill(k);
        for (int a = 0; a < np; ++a) mean_row[a] += row[a] / n;
      }
      cv::Matx66d H = cv::Matx66d::zeros();
      cv::Vec6d b = cv::Vec6d::all(0);
      double zncc = 0;
      for (size_t k = 0; k < n; ++k) {
        fill(k);
        const double sh = (s[k] - ms) / sigma;
        const double res = sh - t[k];
        for (int a = 0; a < np; ++a) {
          row[a] = (row[a] - mean_row[a]) / sigma;
          b[a] += row[a] * res;
          for (int c = 0; c <= a; ++c) H(a, c) += row[a] * row[c];
        }
        zncc += sh * t[k];
      }
      for (int a = 0; a < np; ++a)
        for (int c = 0; c < a; ++c) H(c, a) = H(a, c);
      const double det = H(0, 0) * H(1, 1) - H(0, 1) * H(0, 1);
      if (it == 0) {
        r.zncc = zncc;  // at the input target
        const double lmin = 0.5 * (H(0, 0) + H(1, 1)) -
                            std::sqrt(0.25 * (H(0, 0) - H(1, 1)) * (H(0, 0) - H(1, 1)) +
                                      H(0, 1) * H(0, 1));
        if (lmin < o.min_texture || det <= 0) return r;  // an edge: no 2-D alignment
      }
      cv::Point2f step;
      if (np == 2) {
        step = cv::Point2f(static_cast<float>(-(H(1, 1) * b[0] - H(0, 1) * b[1]) / det),
                           static_cast<float>(-(H(0, 0) * b[1] - H(0, 1) * b[0]) / det));
      } else {
        // Levenberg damping on the map's entries keeps a weakly textured patch's A near J.
        for (int a = 2; a < 6; ++a) H(a, a) *= 1.0 + o.affine_damping;
        cv::Vec6d delta;
        if (!cv::solve(H, -b, delta, cv::DECOMP_CHOLESKY)) return r;
        step = cv::Point2f(static_cast<float>(delta[0]), static_cast<float>(delta[1]));
        A = A + cv::Matx22f(static_cast<float>(delta[2]), static_cast<float>(delta[3]),
                            static_cast<float>(delta[4]), static_cast<float>(delta[5]));
        if (cv::norm(A - J, cv::NORM_INF) > o.max_affine_change) return r;
      }
      d += step;
      if (std::hypot(d.x, d.y) > o.max_shift_px) return r;
      if (std::hypot(step.x, step.y) < 1e-3f) break;
    }
    // Keep the move only if it raised the correlation.
    if (!Patch(p1 + d, A, s, nullptr, nullptr) || !Normalise(s, 1e-6)) return r;
    double zncc = 0;
    for (size_t k = 0; k < n; ++k) zncc += s[k] * t[k];
    if (zncc <= *r.zncc) return r;
    r.moved = true;
    r.target = p1 + d;
    r.zncc = zncc;
    return r;
  }
};

}  // namespace

PatchAlignmentStats AlignPatches(const cv::Mat& image0, const cv::Mat& image1,
                                 const std::vector<cv::Matx22f>& jacobians, Matches& matches,
                                 const PatchAlignmentOptions& options) {
  options.Check();
  ETO_REQUIRE(jacobians.empty() || jacobians.size() == matches.size(),
              "patch alignment: {} jacobians for {} matches", jacobians.size(), matches.size());
  PatchAlignmentStats stats;
  if (matches.empty()) return stats;
  const cv::Mat g0 = SmoothGray(image0, options.blur_sigma);
  const cv::Mat g1 = SmoothGray(image1, options.blur_sigma);
  ETO_REQUIRE(g0.cols >= 2 && g0.rows >= 2 && g1.cols >= 2 && g1.rows >= 2,
              "patch alignment: images must be at least 2x2");
  cv::Mat gx1, gy1;  // central differences
  cv::Sobel(g1, gx1, CV_32F, 1, 0, 1, 0.5, 0, cv::BORDER_REPLICATE);
  cv::Sobel(g1, gy1, CV_32F, 0, 1, 1, 0.5, 0, cv::BORDER_REPLICATE);
  Aligner aligner{g0, g1, gx1, gy1, options, {}};
  for (int dy = -options.radius; dy <= options.radius; ++dy)
    for (int dx = -options.radius; dx <= options.radius; ++dx)
      aligner.offsets.emplace_back(static_cast<float>(dx), static_cast<float>(dy));

  const int n = static_cast<int>(matches.size());
  std::vector<float> shift(n, -1.f);  // -1: kept
  std::vector<char> drop(n, 0);
  cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) {
      const cv::Matx22f J =
          jacobians.empty() || !options.affine ? cv::Matx22f::eye() : jacobians[i];
      const cv::Point2f p1 = matches.keypoints1[i];
      const Aligner::Result r = aligner.Align(matches.keypoints0[i], p1, J);
      if (r.moved) {
        matches.keypoints1[i] = r.target;
        shift[i] = std::hypot(r.target.x - p1.x, r.target.y - p1.y);
      }
      drop[i] = r.zncc && *r.zncc < options.min_zncc;
    }
  });
  double total = 0;
  for (float s : shift) {
    if (s < 0) {
      ++stats.kept;
    } else {
      ++stats.moved;
      total += s;
    }
  }
  Matches kept;
  kept.Reserve(matches.size());
  for (int i = 0; i < n; ++i) {
    if (drop[i]) {
      ++stats.dropped;
    } else {
      kept.Add(matches.keypoints0[i], matches.keypoints1[i], matches.confidence[i]);
    }
  }
  if (stats.dropped) matches = std::move(kept);
  stats.mean_shift_px = stats.moved ? total / stats.moved : 0.0;
  return stats;
}

}  // namespace eto
