#pragma once

// DUSt3R's training criterion, ConfLoss(Regr3D(L21, norm_mode='avg_dis'), alpha) of upstream
// dust3r/losses.py: both pointmaps of a pair (view 1 and view 2, in camera 1) and their ground
// truth are each divided by their mean distance to the origin over the valid pixels of both views;
// the per-pixel Euclidean error is weighted by the confidence, minus alpha log(confidence), and
// averaged over the valid pixels of the batch, per view; the two views' means are summed.

#include <ATen/core/Tensor.h>

namespace test3r::train {

struct PairLossTerms {
  at::Tensor total;             // scalar, differentiable: conf_loss1 + conf_loss2
  double regr1 = 0, regr2 = 0;  // mean normalised Euclidean error per view (monitoring)
};

// pts [B, H, W, 3], conf [B, H, W], valid [B, H, W] bool. `gt*` are in camera 1 (view 1's frame).
PairLossTerms ConfRegr3dLoss(const at::Tensor& pred_pts1, const at::Tensor& pred_conf1,
                             const at::Tensor& pred_pts2, const at::Tensor& pred_conf2,
                             const at::Tensor& gt_pts1, const at::Tensor& gt_pts2,
                             const at::Tensor& valid1, const at::Tensor& valid2, double alpha);

// Upstream normalize_pointcloud(pts1, pts2, 'avg_dis', valid1, valid2): per batch element, the
// sum of |p| over the valid points of both maps divided by their count (+1e-8), clipped at 1e-8.
// Returns the factor [B]; invalid points do not count.
at::Tensor AverageDistanceFactor(const at::Tensor& pts1, const at::Tensor& pts2,
                                 const at::Tensor& valid1, const at::Tensor& valid2);

}  // namespace test3r::train
