// Compiled with -ffp-contract=off (CMakeLists.txt): a multiply and an add fused into one FMA
// round once where OpenCV's build rounds twice, and the bytes would differ.
#include "eto/image/area_resize.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <vector>

#if defined(__GNUC__) && defined(__x86_64__)
#define ETO_AREA_X86 1
#include <immintrin.h>
#endif

#include <opencv2/core/utility.hpp>

#include "eto/util/row_slots.h"

namespace eto {
namespace {

// OpenCV's computeResizeAreaTab for one axis: for each output cell, the source cells it
// covers (a partial first one, whole ones, a partial last one) and the share of the output
// cell each covers, in double and stored as float.
std::vector<std::vector<std::pair<int, float>>> AreaTaps(int source, int target, double scale) {
  std::vector<std::vector<std::pair<int, float>>> taps(target);
  for (int d = 0; d < target; ++d) {
    const double f1 = d * scale, f2 = f1 + scale;
    const double cell = std::min(scale, source - f1);
    int s1 = static_cast<int>(std::ceil(f1)), s2 = static_cast<int>(std::floor(f2));
    s2 = std::min(s2, source - 1);
    s1 = std::min(s1, s2);
    auto& t = taps[d];
    if (s1 - f1 > 1e-3) t.emplace_back(s1 - 1, static_cast<float>((s1 - f1) / cell));
    for (int s = s1; s < s2; ++s) t.emplace_back(s, static_cast<float>(1.0 / cell));
    if (f2 - s2 > 1e-3)
      t.emplace_back(s2, static_cast<float>(std::min(std::min(f2 - s2, 1.0), cell) / cell));
  }
  return taps;
}

#ifndef ETO_AREA_X86
// The horizontal sums of one source row: out[dx cn + c] = sum over t of
// row[(pixel[t][dx]) cn + c] weight[t][dx], the taps in OpenCV's order from 0 (the padded taps
// at the end weigh 0 and add +0). `floats`: the row as floats, 4 values longer (scratch);
// `out` 4 values longer than the cells.
void AreaRowSumsScalar(const uint8_t* row, int64_t row_values, const int* pixel,
                       const float* weight, int64_t taps, int64_t width, int cn, float* floats,
                       float* out) {
  for (int64_t i = 0; i < row_values; ++i) floats[i] = row[i];
  for (int64_t dx = 0; dx < width; ++dx) {
    for (int c = 0; c < cn; ++c) {
      float acc = 0.0f;
      for (int64_t t = 0; t < taps; ++t)
        acc = acc + floats[pixel[t * width + dx] * cn + c] * weight[t * width + dx];
      out[dx * cn + c] = acc;
    }
  }
}
#endif

// One output cell q: sum = 0 + beta_0 sums_0, then + beta_j sums_j in order; rounded to
// nearest (even) and saturated, as OpenCV's saturate_cast<uchar>(float).
uint8_t AreaCell(const float* const* sums, const float* beta, int64_t rows, int64_t q) {
  float acc = 0.0f;
  for (int64_t j = 0; j < rows; ++j) acc = acc + beta[j] * sums[j][q];
  return static_cast<uint8_t>(std::clamp<long>(std::lrint(acc), 0, 255));
}

void AreaRowOutScalar(const float* const* sums, const float* beta, int64_t rows, int64_t cells,
                      uint8_t* out) {
  for (int64_t q = 0; q < cells; ++q) out[q] = AreaCell(sums, beta, rows, q);
}

#ifdef ETO_AREA_X86
// The same operations with each output cell's channels as one vector (SSE, up to 4 channels):
// its taps are consecutive source pixels, so each tap is one unaligned load of the row.
// `floats` holds 4 values more than the row, `out` 4 more than the cells (each store writes 4).
void AreaRowSumsSse(const uint8_t* row, int64_t row_values, const int* pixel, const float* weight,
                    int64_t taps, int64_t width, int cn, float* floats, float* out) {
  for (int64_t i = 0; i < row_values; ++i) floats[i] = row[i];
  for (int64_t dx = 0; dx < width; ++dx) {
    __m128 acc = _mm_setzero_ps();
    for (int64_t t = 0; t < taps; ++t) {
      const __m128 v = _mm_loadu_ps(floats + pixel[t * width + dx] * cn);
      acc = _mm_add_ps(acc, _mm_mul_ps(v, _mm_set1_ps(weight[t * width + dx])));
    }
    _mm_storeu_ps(out + dx * cn, acc);
  }
}

__attribute__((target("avx2"))) void AreaRowOutAvx2(const float* const* sums, const float* beta,
                                                    int64_t rows, int64_t cells, uint8_t* out) {
  // The low byte of each 32-bit lane to the lane's first four bytes, then the two lanes'
  // first four bytes together.
  const __m256i bytes =
      _mm256_setr_epi8(0, 4, 8, 12, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 0, 4, 8, 12, -1,
                       -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
  const __m256i lanes = _mm256_setr_epi32(0, 4, 1, 1, 1, 1, 1, 1);
  const __m256i zero = _mm256_setzero_si256(), top = _mm256_set1_epi32(255);
  int64_t q = 0;
  for (; q + 8 <= cells; q += 8) {
    __m256 acc = _mm256_setzero_ps();
    for (int64_t j = 0; j < rows; ++j)
      acc =
          _mm256_add_ps(acc, _mm256_mul_ps(_mm256_set1_ps(beta[j]), _mm256_loadu_ps(sums[j] + q)));
    // Rounded in the current mode (to nearest, ties to even), as lrint.
    __m256i v = _mm256_min_epi32(_mm256_max_epi32(_mm256_cvtps_epi32(acc), zero), top);
    v = _mm256_permutevar8x32_epi32(_mm256_shuffle_epi8(v, bytes), lanes);
    _mm_storel_epi64(reinterpret_cast<__m128i*>(out + q), _mm256_castsi256_si128(v));
  }
  for (; q < cells; ++q) out[q] = AreaCell(sums, beta, rows, q);
}
#endif

bool HasAvx2() {
#ifdef ETO_AREA_X86
  static const bool avx2 = __builtin_cpu_supports("avx2");
  return avx2;
#else
  return false;
#endif
}

void AreaRowOut(const float* const* sums, const float* beta, int64_t rows, int64_t cells,
                uint8_t* out) {
#ifdef ETO_AREA_X86
  if (HasAvx2()) return AreaRowOutAvx2(sums, beta, rows, cells, out);
#endif
  AreaRowOutScalar(sums, beta, rows, cells, out);
}

void AreaRowSums(const uint8_t* row, int64_t row_values, const int* pixel, const float* weight,
                 int64_t taps, int64_t width, int cn, float* floats, float* out) {
#ifdef ETO_AREA_X86
  AreaRowSumsSse(row, row_values, pixel, weight, taps, width, cn, floats, out);
#else
  AreaRowSumsScalar(row, row_values, pixel, weight, taps, width, cn, floats, out);
#endif
}

}  // namespace

bool ShrinkByArea(const cv::Mat& image, cv::Size size, cv::Mat& out) {
  const int cn = image.channels();
  if (image.empty() || image.depth() != CV_8U || (cn != 1 && cn != 3 && cn != 4)) return false;
  if (size.width <= 0 || size.height <= 0 || size == image.size()) return false;
  // cv::resize's own factors and its test for the whole-number fast path.
  const double scale_x = 1.0 / (static_cast<double>(size.width) / image.cols);
  const double scale_y = 1.0 / (static_cast<double>(size.height) / image.rows);
  if (scale_x < 1 || scale_y < 1) return false;
  const bool whole = std::abs(scale_x - cvRound(scale_x)) < DBL_EPSILON &&
                     std::abs(scale_y - cvRound(scale_y)) < DBL_EPSILON;
  if (whole) return false;

  const auto xtaps = AreaTaps(image.cols, size.width, scale_x);
  const auto ytaps = AreaTaps(image.rows, size.height, scale_y);
  size_t taps = 0;
  for (const auto& t : xtaps) taps = std::max(taps, t.size());
  const int64_t cells = static_cast<int64_t>(size.width) * cn;
  std::vector<int> pixel(taps * size.width);
  std::vector<float> weight(taps * size.width, 0.0f);
  for (int dx = 0; dx < size.width; ++dx) {
    const auto& t = xtaps[dx];
    for (size_t k = 0; k < taps; ++k) {
      pixel[k * size.width + dx] = t[std::min(k, t.size() - 1)].first;
      if (k < t.size()) weight[k * size.width + dx] = t[k].second;
    }
  }

  // Slots for every source row one output row reads, and one more: the rows an output row
  // reads are never evicted while it reads them (the lowest row held goes first).
  int slot_count = 0;
  for (const auto& t : ytaps) slot_count = std::max(slot_count, static_cast<int>(t.size()) + 1);

  cv::Mat result(size, image.type());
  // Each worker takes a band of output rows and keeps the sums of the source rows it has
  // computed until the band moves past them (consecutive output rows share their edge rows).
  cv::parallel_for_(
      cv::Range(0, size.height),
      [&](const cv::Range& band) {
        // Each slot and the row's floats 4 values longer: the vector loads and stores of the
        // last cell reach past it.
        const int64_t stride = cells + 4;
        RowSlots slots(slot_count, stride);
        std::vector<float> floats(static_cast<size_t>(image.cols) * cn + 4, 0.0f);
        const auto sums_of = [&](int sy) {
          return slots.Get(sy, [&](float* sums) {
            AreaRowSums(image.ptr<uint8_t>(sy), static_cast<int64_t>(image.cols) * cn, pixel.data(),
                        weight.data(), static_cast<int64_t>(taps), size.width, cn, floats.data(),
                        sums);
          });
        };
        std::vector<const float*> rows;
        std::vector<float> beta;
        for (int dy = band.start; dy < band.end; ++dy) {
          rows.clear();
          beta.clear();
          for (const auto& [sy, b] : ytaps[dy]) {
            rows.push_back(sums_of(sy));
            beta.push_back(b);
          }
          AreaRowOut(rows.data(), beta.data(), static_cast<int64_t>(rows.size()), cells,
                     result.ptr<uint8_t>(dy));
        }
      },
      std::max(1, cv::getNumThreads()));
  out = result;
  return true;
}

void ResizeByArea(const cv::Mat& image, cv::Size size, cv::Mat& out) {
  if (!ShrinkByArea(image, size, out)) cv::resize(image, out, size, 0, 0, cv::INTER_AREA);
}

}  // namespace eto
