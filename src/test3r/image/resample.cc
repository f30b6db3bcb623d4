#include "test3r/image/resample.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "test3r/util/error.h"

namespace test3r::image {
namespace {

// Pillow keeps 8 bits for the result and 2 for overshoot of the negative-lobed filters.
constexpr int kPrecisionBits = 32 - 8 - 2;
constexpr double kPi = 3.14159265358979323846;

double Bicubic(double x) {
  constexpr double a = -0.5;
  x = std::abs(x);
  if (x < 1.0) return ((a + 2.0) * x - (a + 3.0)) * x * x + 1;
  if (x < 2.0) return (((x - 5) * x + 8) * x - 4) * a;
  return 0.0;
}

double Sinc(double x) {
  if (x == 0.0) return 1.0;
  x *= kPi;
  return std::sin(x) / x;
}

double Lanczos(double x) {
  // Truncated to [-3, 3) exactly as Pillow does (the interval is half-open).
  if (-3.0 <= x && x < 3.0) return Sinc(x) * Sinc(x / 3);
  return 0.0;
}

// The fixed-point taps of one 1-D resampling, Pillow's precompute_coeffs + normalize_coeffs_8bpc
// for the full-image box (in0 = 0, in1 = in_size).
struct Taps {
  int stride = 0;               // Pillow's ksize: room reserved per output sample
  std::vector<int> first;       // first input sample used by each output sample
  std::vector<int> count;       // number of input samples used
  std::vector<int32_t> weight;  // [out_size * stride], 22-bit fixed point
};

Taps ComputeTaps(int in_size, int out_size, ResampleFilter filter) {
  double (*kernel)(double) = filter == ResampleFilter::kLanczos ? Lanczos : Bicubic;
  const double kernel_support = filter == ResampleFilter::kLanczos ? 3.0 : 2.0;

  const double scale = static_cast<double>(in_size) / out_size;
  const double filterscale = std::max(scale, 1.0);  // widen the kernel only when shrinking
  const double support = kernel_support * filterscale;
  // Pillow multiplies by the reciprocal rather than dividing; keep that for identical weights.
  const double inv_filterscale = 1.0 / filterscale;

  Taps taps;
  taps.stride = static_cast<int>(std::ceil(support)) * 2 + 1;
  taps.first.resize(out_size);
  taps.count.resize(out_size);
  taps.weight.assign(static_cast<size_t>(out_size) * taps.stride, 0);
  std::vector<double> w(taps.stride);
  for (int xx = 0; xx < out_size; ++xx) {
    const double center = (xx + 0.5) * scale;
    // "(int)(v + 0.5)" truncates toward zero, so it rounds only non-negative values; this is
    // Pillow's exact bound computation, clamping included.
    const int xmin = std::max(static_cast<int>(center - support + 0.5), 0);
    const int xmax = std::min(static_cast<int>(center + support + 0.5), in_size) - xmin;
    double sum = 0.0;
    for (int x = 0; x < xmax; ++x) {
      w[x] = kernel((x + xmin - center + 0.5) * inv_filterscale);
      sum += w[x];
    }
    int32_t* k = &taps.weight[static_cast<size_t>(xx) * taps.stride];
    for (int x = 0; x < xmax; ++x) {
      const double normalised = sum != 0.0 ? w[x] / sum : w[x];
      // Round half away from zero, via truncation, as Pillow does.
      const double fixed = normalised * (1 << kPrecisionBits);
      k[x] = static_cast<int32_t>(normalised < 0 ? fixed - 0.5 : fixed + 0.5);
    }
    taps.first[xx] = xmin;
    taps.count[xx] = xmax;
  }
  return taps;
}

// Pillow's clip8: the accumulator (which starts at 1 << 21, i.e. +0.5) shifted right
// arithmetically (a floor), then clamped to [0, 255].
uint8_t Clip8(int32_t acc) {
  return static_cast<uint8_t>(std::clamp(acc >> kPrecisionBits, 0, 255));
}

// Resamples rows [row0, row0 + rows) of `in` horizontally.
cv::Mat ResampleHorizontal(const cv::Mat& in, int row0, int rows, const Taps& taps) {
  const int channels = in.channels();
  const int out_width = static_cast<int>(taps.first.size());
  cv::Mat out(rows, out_width, in.type());
  cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
    for (int y = range.start; y < range.end; ++y) {
      const uint8_t* src = in.ptr<uint8_t>(row0 + y);
      uint8_t* dst = out.ptr<uint8_t>(y);
      for (int xx = 0; xx < out_width; ++xx) {
        const int32_t* k = &taps.weight[static_cast<size_t>(xx) * taps.stride];
        const uint8_t* s = src + static_cast<size_t>(taps.first[xx]) * channels;
        for (int c = 0; c < channels; ++c) {
          int32_t acc = 1 << (kPrecisionBits - 1);
          for (int x = 0; x < taps.count[xx]; ++x) acc += s[x * channels + c] * k[x];
          dst[xx * channels + c] = Clip8(acc);
        }
      }
    }
  });
  return out;
}

// Resamples `in` vertically; `row0` is the source row held in row 0 of `in`.
cv::Mat ResampleVertical(const cv::Mat& in, int row0, const Taps& taps) {
  const int out_height = static_cast<int>(taps.first.size());
  const int values = in.cols * in.channels();
  cv::Mat out(out_height, in.cols, in.type());
  cv::parallel_for_(cv::Range(0, out_height), [&](const cv::Range& range) {
    std::vector<int32_t> acc(values);
    for (int yy = range.start; yy < range.end; ++yy) {
      const int32_t* k = &taps.weight[static_cast<size_t>(yy) * taps.stride];
      std::fill(acc.begin(), acc.end(), 1 << (kPrecisionBits - 1));
      // Row by row, for cache-friendly access; the integer sums do not depend on the order.
      for (int y = 0; y < taps.count[yy]; ++y) {
        const uint8_t* src = in.ptr<uint8_t>(taps.first[yy] - row0 + y);
        for (int i = 0; i < values; ++i) acc[i] += src[i] * k[y];
      }
      uint8_t* dst = out.ptr<uint8_t>(yy);
      for (int i = 0; i < values; ++i) dst[i] = Clip8(acc[i]);
    }
  });
  return out;
}

}  // namespace

cv::Mat ResizePil(const cv::Mat& image, int width, int height, ResampleFilter filter) {
  if (image.empty() || image.depth() != CV_8U || image.channels() > 4) {
    Fail("ResizePil: expected a non-empty 8-bit image with 1 to 4 channels, got ", image.cols, "x",
         image.rows, " of OpenCV type ", image.type());
  }
  if (width <= 0 || height <= 0) Fail("ResizePil: invalid target size ", width, "x", height);

  // Pillow's need_horizontal / need_vertical for the full-image box.
  const bool need_horizontal = width != image.cols;
  const bool need_vertical = height != image.rows;
  if (!need_horizontal && !need_vertical) return image.clone();

  const Taps vertical = ComputeTaps(image.rows, height, filter);
  if (!need_horizontal) return ResampleVertical(image, 0, vertical);

  // Only the source rows the vertical pass reads are resampled horizontally (Pillow's ybox).
  // When the height is unchanged these are all rows, so the result is the full image.
  const int row_first = vertical.first.front();
  const int row_last = vertical.first.back() + vertical.count.back();
  const cv::Mat horizontal = ResampleHorizontal(image, row_first, row_last - row_first,
                                                ComputeTaps(image.cols, width, filter));
  if (!need_vertical) return horizontal;
  return ResampleVertical(horizontal, row_first, vertical);
}

}  // namespace test3r::image
