#pragma once

// Private state of GlobalAligner, shared by global_aligner.cc (optimiser) and init.cc
// (initialisation). Not part of the public API.

#include <ATen/core/Tensor.h>

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "test3r/align/geometry.h"
#include "test3r/align/global_aligner.h"

namespace test3r::align {

struct GlobalAligner::Impl {
  GlobalAlignOptions opt;
  int n = 0;  // images
  int num_edges = 0;
  std::vector<Edge> edges;
  std::vector<std::pair<int64_t, int64_t>> shapes;  // (H, W)
  int64_t max_area = 0;
  at::TensorOptions fopt;  // float32 on the predictions' device

  // Inputs, per edge, on the device, as given (shared with the caller's PairPredictions): points
  // float32 or float16, confidences float32, bfloat16 or float16 (PairStorage); other dtypes are
  // converted to float32. PredI(e) ... ConfJ(e) are their float32 values.
  std::vector<at::Tensor> pred_i, pred_j, conf_i, conf_j;
  std::vector<at::Tensor> im_conf;  // per image [H, W] float32
  std::vector<double> edge_scores;  // mean(conf_i) * mean(conf_j), as upstream's edge_conf
  // Per edge [H*W] conf_trf(conf): float32 for float32 confidences, else float16 where it fits.
  std::vector<at::Tensor> weight_i, weight_j;

  // The float32 stacks of the autograd loss (off the CPU, or with active adaptors), zero padded
  // to max_area, made on first use: [E, A, 3] and [E, A]. The CPU kernel reads the per-edge
  // tensors instead.
  mutable at::Tensor stacked_pred_i, stacked_pred_j, stacked_weight_i, stacked_weight_j;
  void MakeStacks() const;

  at::Tensor grid;    // [n, A, 2]
  at::Tensor pp0;     // [n, 2] = (W/2, H/2)
  at::Tensor ei, ej;  // [E] int64
  double total_area_i = 0, total_area_j = 0;

  bool norm_pw_scale = true;
  bool poses_known = false, focals_known = false, pp_known = false;
  bool adaptors_active = false;      // false: the adaptors are exactly 1 and are skipped
  std::vector<double> focal_priors;  // [n] pixels, 0 = none (empty without priors)
  at::Tensor focal_grad_mask;        // [n, 1]: 0 where a fixed prior's focal is not optimised

  // Raw parameters.
  at::Tensor pw_poses, pw_adaptors, im_poses, im_depthmaps, im_focals, im_pp;

  struct AdamState {
    at::Tensor exp_avg, exp_avg_sq;
    int64_t step = 0;
  };
  std::map<std::string, AdamState> adam;
  std::vector<double> loss_curve;

  at::Tensor PredI(int e) const { return pred_i[e].to(fopt); }
  at::Tensor PredJ(int e) const { return pred_j[e].to(fopt); }
  at::Tensor ConfI(int e) const { return conf_i[e].to(fopt); }
  at::Tensor ConfJ(int e) const { return conf_j[e].to(fopt); }

  at::Tensor& Param(const std::string& name);
  const at::Tensor& Param(const std::string& name) const;
  bool Trainable(const std::string& name) const;

  // Forward pieces (differentiable).
  at::Tensor FocalsRaw() const;           // [n, 1]
  at::Tensor PrincipalPointsRaw() const;  // [n, 2]
  at::Tensor WorldPts() const;            // [n, A, 3]
  at::Tensor PwScale() const;             // [E]
  at::Tensor Adaptors() const;            // [E, 3]
  at::Tensor Loss() const;

  // Setters used by the initialisations (no grad), as upstream's _set_pose / _set_depthmap /
  // _set_focal; they are ignored for known (frozen) quantities unless force.
  void SetPwPose(int e, const Similarity& sim);
  void SetImPose(int i, const at::Tensor& cam_to_world);
  void SetDepthmap(int i, const at::Tensor& depth);
  void SetFocal(int i, double focal);

  // The camera seeing pts3d (the view's points in some frame), as upstream fast_pnp, by
  // options.pnp (an Error when unset); own_pts / own_conf: the view in its own camera frame.
  std::optional<PnpResult> SolvePnp(const at::Tensor& pts3d, const at::Tensor& mask,
                                    std::optional<double> focal, double cx, double cy,
                                    const at::Tensor& own_pts, const at::Tensor& own_conf) const;
  // The edge whose pred_i is view `view` in its own camera frame with the best score, or -1.
  int BestOwnEdge(int view) const;
};

}  // namespace test3r::align
