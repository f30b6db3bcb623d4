#include "test3r/train/loss.h"

#include <torch/torch.h>

namespace test3r::train {

at::Tensor AverageDistanceFactor(const at::Tensor& pts1, const at::Tensor& pts2,
                                 const at::Tensor& valid1, const at::Tensor& valid2) {
  // Invalid points are zeroed (upstream invalid_to_zeros) so that they add nothing to the sum.
  const auto batch = pts1.size(0);
  const at::Tensor dis1 = (pts1.norm(2, -1) * valid1).reshape({batch, -1}).sum(1);
  const at::Tensor dis2 = (pts2.norm(2, -1) * valid2).reshape({batch, -1}).sum(1);
  const at::Tensor count = valid1.reshape({batch, -1}).sum(1) + valid2.reshape({batch, -1}).sum(1);
  return ((dis1 + dis2) / (count.to(pts1.scalar_type()) + 1e-8)).clamp_min(1e-8);
}

PairLossTerms ConfRegr3dLoss(const at::Tensor& pred_pts1, const at::Tensor& pred_conf1,
                             const at::Tensor& pred_pts2, const at::Tensor& pred_conf2,
                             const at::Tensor& gt_pts1, const at::Tensor& gt_pts2,
                             const at::Tensor& valid1, const at::Tensor& valid2, double alpha) {
  auto scale = [](const at::Tensor& factor) { return factor.view({-1, 1, 1, 1}); };
  const at::Tensor pred_factor = AverageDistanceFactor(pred_pts1, pred_pts2, valid1, valid2);
  const at::Tensor gt_factor = AverageDistanceFactor(gt_pts1, gt_pts2, valid1, valid2);
  const at::Tensor err1 = (pred_pts1 / scale(pred_factor) - gt_pts1 / scale(gt_factor))
                              .norm(2, -1)
                              .masked_select(valid1);
  const at::Tensor err2 = (pred_pts2 / scale(pred_factor) - gt_pts2 / scale(gt_factor))
                              .norm(2, -1)
                              .masked_select(valid2);
  const at::Tensor conf1 = pred_conf1.masked_select(valid1);
  const at::Tensor conf2 = pred_conf2.masked_select(valid2);
  // An empty view contributes 0, as upstream's nan protection does.
  auto term = [alpha](const at::Tensor& err, const at::Tensor& conf) {
    if (err.numel() == 0) return torch::zeros({}, err.options());
    return (err * conf - alpha * conf.log()).mean();
  };
  PairLossTerms terms;
  terms.total = term(err1, conf1) + term(err2, conf2);
  terms.regr1 = err1.numel() ? err1.mean().item<double>() : 0.0;
  terms.regr2 = err2.numel() ? err2.mean().item<double>() : 0.0;
  return terms;
}

}  // namespace test3r::train
