#pragma once

// Synthetic pairwise predictions of a known scene, for the benchmark and for tests that need
// realistic inputs to the alignment without running a network.

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

#include "test3r/align/pair_predictions.h"

namespace test3r::align {

struct SyntheticScene {
  align::PairPredictions predictions;  // CPU, in the order of the edges (storage: float32)
  at::Tensor cams_to_world;            // [n, 4, 4] float32 ground truth (OpenCV axes)
  double focal = 0;                    // ground-truth focal, pixels (principal point W/2, H/2)
  std::vector<at::Tensor> depthmaps;   // [H, W] ground-truth z-depth per image
};

// n cameras on an arc of radius 4 (10 degrees apart, at most 40 degrees in all) looking at the
// centre of a bumpy wall (z = 4 + 0.2 sin(1.5 x) cos(1.5 y)), focal 0.8 W. For each edge
// (i, j): pred_i = s (points of view i in camera i + noise), pred_j = s (points of view j in
// camera i + noise), with s ~ U(0.5, 2) per edge, noise N(0, (noise * 4)^2) and confidences
// 1 + exp(N(0, 1)), like the ga_synthetic fixture.
// With storage compact, each edge is made compact as soon as it is drawn (a scene of hundreds of
// 512x384 pairs never exists in float32).
SyntheticScene MakeSyntheticScene(int n, const std::vector<align::Edge>& edges, int height,
                                  int width, uint64_t seed = 0, double noise = 0.005,
                                  PairStorage storage = PairStorage::kFloat32);

}  // namespace test3r::align
