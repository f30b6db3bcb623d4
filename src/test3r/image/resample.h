#pragma once

#include <opencv2/core.hpp>

namespace test3r::image {

// The two filters upstream DUSt3R uses: LANCZOS when shrinking, BICUBIC (a = -0.5) otherwise.
enum class ResampleFilter { kBicubic, kLanczos };

// Resizes an 8-bit image (CV_8UC1..CV_8UC4, channels resampled independently) to width x height
// exactly like Pillow's Image.resize(size, filter) on an 8-bit mode (src/libImaging/Resample.c,
// Pillow 9.4): antialiased separable convolution, horizontal pass first into an 8-bit
// intermediate, then vertical pass, both in 22-bit fixed point. A pass whose dimension is
// unchanged is skipped, and an unchanged size returns a copy. This is the project's one
// hand-written resize; OpenCV's filters neither antialias nor round the same way.
cv::Mat ResizePil(const cv::Mat& image, int width, int height, ResampleFilter filter);

}  // namespace test3r::image
