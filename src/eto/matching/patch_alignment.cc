#include "eto/matching/patch_alignment.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

#include "eto/util/check.h"
#include "eto/util/runtime.h"
#include "eto/util/vector_clones.h"

namespace eto {

void PatchAlignmentOptions::Check() const {
  ETO_REQUIRE(radius >= 1 && radius <= 16, "patch alignment: radius in [1, 16], got {}", radius);
  ETO_REQUIRE(iterations >= 1 && iterations <= 50, "patch alignment: iterations in [1, 50], got {}",
              iterations);
  ETO_REQUIRE(
      max_shift_px > 0 && blur_sigma >= 0 && min_texture >= 0 && min_contrast >= 0 && min_zncc <= 1,
      "patch alignment: need max_shift_px > 0, blur_sigma >= 0, min_texture >= 0, "
      "min_contrast >= 0, min_zncc <= 1");
  ETO_REQUIRE(sample_step >= 1 && radius % sample_step == 0,
              "patch alignment: sample_step must be >= 1 and divide radius ({}), got {}", radius,
              sample_step);
  ETO_REQUIRE(converged_px > 0, "patch alignment: converged_px must be > 0, got {}", converged_px);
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

inline bool Inside(const cv::Mat& m, float x, float y) {
  return x >= 0 && y >= 0 && x <= m.cols - 1 && y <= m.rows - 1;
}

// Zero-mean, unit-norm copy of v in place; returns the norm it divided by (of v minus its
// mean), 0 when v is (nearly) constant (v then left centred only).
double Normalise(std::vector<float>& v, double min_std) {
  double mean = 0;
  for (float x : v) mean += x;
  mean /= v.size();
  double norm = 0;
  for (float& x : v) {
    x -= static_cast<float>(mean);
    norm += static_cast<double>(x) * x;
  }
  norm = std::sqrt(norm);
  if (norm < min_std * std::sqrt(static_cast<double>(v.size()))) return 0.0;
  for (float& x : v) x = static_cast<float>(x / norm);
  return norm;
}

// Sums over a patch's samples, as vector code (`#pragma omp simd` reassociates them).
inline float Sum(const float* a, int n) {
  float sum = 0;
#pragma omp simd reduction(+ : sum)
  for (int k = 0; k < n; ++k) sum += a[k];
  return sum;
}

inline float Dot(const float* a, const float* b, int n) {
  float sum = 0;
#pragma omp simd reduction(+ : sum)
  for (int k = 0; k < n; ++k) sum += a[k] * b[k];
  return sum;
}

struct Aligner {
  const cv::Mat &g0, &gx0, &gy0, &g1;
  const PatchAlignmentOptions& o;
  // Patch sample offsets u, row-major, as two arrays (so that the samples run as vector code).
  std::vector<float> offsets_x, offsets_y;

  // One match's patches, per sample k (structure of arrays, so that the sums over the
  // samples run as vector code): image 0's normalised patch t^, the steepest-descent rows
  // sd[a], and image 1's latest patch s. One per thread, reused for its matches.
  struct Scratch {
    explicit Scratch(size_t n) : t(n), s(n) {
      for (auto& row : sd) row.resize(n);
    }
    std::vector<float> t, s;
    std::array<std::vector<float>, 6> sd;
  };

  // Image 0 and its gradients at (x, y) (inside the image): one bilinear weighting for all three.
  float SampleWithGradient(float x, float y, float& gx, float& gy) const {
    const int x0 = std::min(static_cast<int>(x), g0.cols - 2);
    const int y0 = std::min(static_cast<int>(y), g0.rows - 2);
    const float ax = x - x0, ay = y - y0;
    const float w00 = (1 - ay) * (1 - ax), w01 = (1 - ay) * ax, w10 = ay * (1 - ax), w11 = ay * ax;
    const auto read = [&](const cv::Mat& m) {
      const float* r0 = m.ptr<float>(y0) + x0;
      const float* r1 = m.ptr<float>(y0 + 1) + x0;
      return w00 * r0[0] + w01 * r0[1] + w10 * r1[0] + w11 * r1[1];
    };
    gx = read(gx0);
    gy = read(gy0);
    return read(g0);
  }

  // Image 1's patch s at p1 through the linear map A, reduced to what a step needs: its ZNCC
  // with image 0's normalised patch t^, and the steepest-descent rows' products with the
  // normalised patch, sd . s^. s is centred on its mean first: t^ and the rows have zero
  // mean, so the products are the same, and the sums of small centred values keep float
  // precision on nearly flat patches. False when the patch leaves the image (its four
  // corners bound it).
  struct Moments {
    double zncc = 0;
    cv::Vec6d sd_s = cv::Vec6d::all(0);
    bool flat = false;  // s's deviation under min_contrast
  };
  bool Measure(const cv::Point2f& p1, const cv::Matx22f& A, int np, Scratch& w, Moments& m) const {
    const float R = static_cast<float>(o.radius);
    for (const float cx : {-R, R})
      for (const float cy : {-R, R})
        if (!Inside(g1, p1.x + A(0, 0) * cx + A(0, 1) * cy, p1.y + A(1, 0) * cx + A(1, 1) * cy))
          return false;
    const int n = static_cast<int>(offsets_x.size());
    float* s = w.s.data();
    const float* t = w.t.data();
    // Bilinear reads of image 1 (kept inside [0, w-1] x [0, h-1]), written on its rows so that
    // the samples run as vector code (gathers, in the AVX2 clone of Align).
    const float xmax = g1.cols - 1.f, ymax = g1.rows - 1.f;
    const int x_last = g1.cols - 2, y_last = g1.rows - 2;
    const float* base = g1.ptr<float>(0);
    const int stride = static_cast<int>(g1.step1());
    const float *ux = offsets_x.data(), *uy = offsets_y.data();
    const float px = p1.x, py = p1.y;
    const float a00 = A(0, 0), a01 = A(0, 1), a10 = A(1, 0), a11 = A(1, 1);
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const float x = std::min(std::max(px + a00 * ux[k] + a01 * uy[k], 0.f), xmax);
      const float y = std::min(std::max(py + a10 * ux[k] + a11 * uy[k], 0.f), ymax);
      const int x0 = std::min(static_cast<int>(x), x_last);
      const int y0 = std::min(static_cast<int>(y), y_last);
      const float ax = x - x0, ay = y - y0;
      const int i = y0 * stride + x0;
      s[k] = (1 - ay) * ((1 - ax) * base[i] + ax * base[i + 1]) +
             ay * ((1 - ax) * base[i + stride] + ax * base[i + stride + 1]);
    }
    const float mean = Sum(s, n) / static_cast<float>(n);
#pragma omp simd
    for (int k = 0; k < n; ++k) s[k] -= mean;
    const double sigma = std::sqrt(static_cast<double>(Dot(s, s, n)));
    m.flat = sigma < std::max(o.min_contrast, 1e-6) * std::sqrt(static_cast<double>(n));
    if (m.flat) return true;
    m.zncc = Dot(s, t, n) / sigma;
    for (int a = 0; a < np; ++a) m.sd_s[a] = Dot(s, w.sd[a].data(), n) / sigma;
    return true;
  }

  // One match: where its target goes (`moved`) and the patches' correlation there, when the
  // patches could be compared (inside both images, image 0's patch not flat).
  struct Result {
    bool moved = false;
    cv::Point2f target;
    std::optional<double> zncc;
  };

  // Inverse-compositional Gauss-Newton (Baker and Matthews) on the ZNCC residual
  // r = s^ - t^: image 1's patch s is sampled through the warp W(u) = p1 + d + A u (A starts
  // at J), t is image 0's patch; both are normalised to zero mean and unit norm. The
  // linearisation is taken on image 0's patch, so its steepest-descent rows
  // (row - mean row) / |t - mean t|, rows [tx, ty] or, with estimate_affine, [tx, ty, tx ux,
  // tx uy, ty ux, ty uy], and their normal matrix are computed once per match; each step
  // solves for the template warp W_D(u) = delta + (I + D) u and composes W with its inverse.
  ETO_VECTOR_CLONES Result Align(const cv::Point2f& p0, const cv::Point2f& p1, const cv::Matx22f& J,
                                 Scratch& w) const {
    Result r;
    const size_t n = offsets_x.size();
    const int np = o.estimate_affine ? 6 : 2;
    std::vector<float>& t = w.t;
    auto& sd = w.sd;
    for (size_t k = 0; k < n; ++k) {
      const float ux = offsets_x[k], uy = offsets_y[k];
      const float x = p0.x + ux, y = p0.y + uy;
      if (!Inside(g0, x, y)) return r;
      float tx, ty;
      t[k] = SampleWithGradient(x, y, tx, ty);
      const float row[6] = {tx, ty, tx * ux, tx * uy, ty * ux, ty * uy};
      for (int a = 0; a < 6; ++a) sd[a][k] = row[a];
    }
    const double norm_t = Normalise(t, o.min_contrast);
    if (norm_t == 0.0) return r;
    const int nk = static_cast<int>(n);
    const float inv_norm = static_cast<float>(1.0 / norm_t);
    for (auto& row : sd) {
      float* v = row.data();
      const float mean = Sum(v, nk) / static_cast<float>(nk);
#pragma omp simd
      for (int k = 0; k < nk; ++k) v[k] = (v[k] - mean) * inv_norm;
    }
    cv::Matx66d H = cv::Matx66d::zeros();
    cv::Vec6d sd_t = cv::Vec6d::all(0);  // sd . t^, constant
    for (int a = 0; a < np; ++a) {
      sd_t[a] = Dot(sd[a].data(), t.data(), nk);
      for (int c = 0; c <= a; ++c) H(a, c) = Dot(sd[a].data(), sd[c].data(), nk);
    }
    for (int a = 0; a < np; ++a)
      for (int c = 0; c < a; ++c) H(c, a) = H(a, c);
    // Texture: the smallest eigenvalue of the shift block; an edge allows no 2-D alignment.
    const double det = H(0, 0) * H(1, 1) - H(0, 1) * H(0, 1);
    const double lmin =
        0.5 * (H(0, 0) + H(1, 1)) -
        std::sqrt(0.25 * (H(0, 0) - H(1, 1)) * (H(0, 0) - H(1, 1)) + H(0, 1) * H(0, 1));
    const bool textured = lmin >= o.min_texture && det > 0;
    cv::Matx66d Hinv;
    if (textured && np == 6) {
      // Levenberg damping on the map's entries keeps a weakly textured patch's A near J.
      for (int a = 2; a < 6; ++a) H(a, a) *= 1.0 + o.affine_damping;
      if (!cv::invert(H, Hinv, cv::DECOMP_CHOLESKY)) return r;
    }
    cv::Point2f d(0, 0);
    cv::Matx22f A = J;
    Moments m;
    for (int it = 0; it < o.iterations; ++it) {
      if (!Measure(p1 + d, A, textured ? np : 0, w, m)) return r;
      if (m.flat) {
        if (it == 0) r.zncc = 0.0;  // a textured patch against a flat one: no correlation
        return r;
      }
      if (it == 0) {
        r.zncc = m.zncc;  // at the input target
        if (!textured) return r;
      }
      const cv::Vec6d b = m.sd_s - sd_t;  // sd . (s^ - t^)
      cv::Point2f delta;
      if (np == 2) {
        delta = cv::Point2f(static_cast<float>((H(1, 1) * b[0] - H(0, 1) * b[1]) / det),
                            static_cast<float>((H(0, 0) * b[1] - H(0, 1) * b[0]) / det));
      } else {
        const cv::Vec6d p = Hinv * b;
        delta = cv::Point2f(static_cast<float>(p[0]), static_cast<float>(p[1]));
        const cv::Matx22f ID(static_cast<float>(1 + p[2]), static_cast<float>(p[3]),
                             static_cast<float>(p[4]), static_cast<float>(1 + p[5]));
        if (!(std::abs(cv::determinant(ID)) > 1e-3)) return r;
        A = A * ID.inv();
        if (cv::norm(A - J, cv::NORM_INF) > o.max_affine_change) return r;
      }
      // W o W_D^-1 (u) = p1 + d + A (I + D)^-1 (u - delta): the shift moves by -A_new delta.
      const cv::Point2f step = -(A * delta);
      d += step;
      if (std::hypot(d.x, d.y) > o.max_shift_px) return r;
      if (std::hypot(step.x, step.y) < o.converged_px) break;
    }
    // Keep the move only if it raised the correlation.
    if (!Measure(p1 + d, A, 0, w, m) || m.flat || m.zncc <= *r.zncc) return r;
    r.moved = true;
    r.target = p1 + d;
    r.zncc = m.zncc;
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
  cv::Mat gx0, gy0;  // central differences of image 0 (the linearisation's side)
  cv::Sobel(g0, gx0, CV_32F, 1, 0, 1, 0.5, 0, cv::BORDER_REPLICATE);
  cv::Sobel(g0, gy0, CV_32F, 0, 1, 1, 0.5, 0, cv::BORDER_REPLICATE);
  Aligner aligner{g0, gx0, gy0, g1, options, {}, {}};
  for (int dy = -options.radius; dy <= options.radius; dy += options.sample_step)
    for (int dx = -options.radius; dx <= options.radius; dx += options.sample_step) {
      aligner.offsets_x.push_back(static_cast<float>(dx));
      aligner.offsets_y.push_back(static_cast<float>(dy));
    }

  const int n = static_cast<int>(matches.size());
  std::vector<float> shift(n, -1.f);  // -1: kept
  std::vector<char> drop(n, 0);
  ParallelChunks(n, 16, [&](int64_t begin, int64_t end) {
    Aligner::Scratch scratch(aligner.offsets_x.size());
    for (int64_t i = begin; i < end; ++i) {
      const cv::Matx22f J =
          jacobians.empty() || !options.affine ? cv::Matx22f::eye() : jacobians[i];
      const cv::Point2f p1 = matches.keypoints1[i];
      const Aligner::Result r = aligner.Align(matches.keypoints0[i], p1, J, scratch);
      if (r.moved) {
        matches.keypoints1[i] = r.target;
        shift[i] = std::hypot(r.target.x - p1.x, r.target.y - p1.y);
      }
      drop[i] = (r.zncc && *r.zncc < options.min_zncc) || (!r.moved && !options.keep_unaligned);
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
