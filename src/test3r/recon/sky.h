#pragma once

// Upstream's simple sky segmentation (dust3r/viz.py segment_sky, used by the demo's mask_sky), with
// OpenCV.

#include <ATen/core/Tensor.h>

namespace test3r::recon {

// rgb [H, W, 3] uint8 (image::Image::rgb) -> [H, W] bool, true where the pixel is "sky". Steps, as
// upstream: the pixels go through upstream's float round trip (uint8 -> [-1, 1] -> [0, 1] -> x255,
// truncated), are converted with COLOR_BGR2HSV although they are RGB (upstream's quirk, kept: its
// "blue" hue range 0..30 therefore selects blue-to-cyan pixels); mask = hue in [0, 30] and value
// >= 100, or luminous grey (S < 10 and V > 150, S < 30 and V > 180, S < 50 and V > 220); a binary
// opening with a 5x5 square (scipy semantics: outside the image counts as background); then only
// the 8-connected components larger than half the largest one are kept.
at::Tensor SegmentSky(const at::Tensor& rgb);

}  // namespace test3r::recon
