#pragma once

// Training pairs from posed RGB-D views (a synthetic dataset written by `test3r synth`, or any
// dataset eval's loaders read): per pair the two network images and the ground-truth pointmaps of
// both views in the first view's camera, with their validity masks (upstream's Regr3D inputs).

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "test3r/eval/datasets.h"

namespace test3r::train {

struct TrainView {
  at::Tensor image;         // [3, H, W] float32, normalised to [-1, 1] like image::Image::tensor
  at::Tensor points;        // [H, W, 3] float32 world points (OpenCV-axes cameras)
  at::Tensor valid;         // [H, W] bool
  at::Tensor world_to_cam;  // [4, 4] float32
};

struct PairBatch {
  at::Tensor image1, image2;    // [B, 3, H, W]
  at::Tensor gt_pts1, gt_pts2;  // [B, H, W, 3] in camera 1
  at::Tensor valid1, valid2;    // [B, H, W]
};

class PairSampler {
 public:
  // Loads every scene of the dataset (all views in memory; the small training sets fit).
  // Error when a scene has fewer than two views or views of different sizes.
  PairSampler(eval::DatasetKind kind, const eval::DatasetOptions& options);
  // From already loaded scenes (tests).
  explicit PairSampler(std::vector<std::vector<TrainView>> scenes);

  // `batch` pairs: a scene uniformly at random, then two distinct views of it in random order.
  PairBatch Sample(int batch, std::mt19937_64& rng) const;

  size_t num_scenes() const { return scenes_.size(); }
  size_t num_views() const;
  int64_t height() const;
  int64_t width() const;

  // One view of an evaluation scene as a training view (depth 0 = invalid).
  static TrainView MakeView(const eval::EvalScene& scene, size_t view);

 private:
  std::vector<std::vector<TrainView>> scenes_;
};

}  // namespace test3r::train
