#pragma once

// The paper's metrics.
//
// 3D reconstruction (Table 1; Test3R eval/mv_recon, the CUT3R / Spann3R protocol): both clouds in
// the first camera's frame, shifted by their median depth and the prediction scaled to the ground
// truth's median distance to its median centre (NormalizeScaleShift), then point-to-point ICP of
// the prediction onto the ground truth, normals on both, and nearest-neighbour Accuracy (pred ->
// GT), Completion (GT -> pred) and normal consistency |<n_gt, n_pred>| in both directions
// (EvaluateReconstruction; Open3D for ICP, normals and the kd-tree, as upstream).
//
// Multi-view depth (Table 2; RobustMVD's MultiViewDepthEvaluation with alignment "median"):
// AbsRel and the inlier ratio at 1.03, in percent (EvaluateDepth).
//
// Per-view depth of a 3D reconstruction (beside Table 1's metrics, which a prediction collapsed
// into a small blob inside the ground truth can score well on): each view's depth median-scaled
// to its ground truth, then AbsRel, delta < 1.25 and tau = delta < 1.03 as fractions
// (EvaluateViewDepth), averaged over views and scenes.

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace test3r::eval {

using Point3 = std::array<double, 3>;
using Pose = std::array<double, 16>;  // 4x4 row-major, cam-to-world unless said otherwise

Pose IdentityPose();
Point3 Transform(const Pose& pose, const Point3& p);
Pose InversePose(const Pose& rigid);  // of a rigid (rotation + translation) transform

// numpy.median: the mean of the two middle values for an even count. NaN for an empty input.
double Median(std::vector<double> values);
// torch.median / nanmedian: the lower middle value. NaN for an empty input.
double LowerMedian(std::vector<double> values);

// ---- 3D reconstruction ----

struct NormalizedClouds {
  std::vector<Point3> pred;  // valid points only, view-major then row-major, in the GT world
  std::vector<Point3> gt;
  double pred_shift_z = 0, gt_shift_z = 0;  // lower-median depth subtracted before scaling
  double pred_scale = 0, gt_scale = 0;      // median distance to the per-axis median centre
};

// Test3R's criterion Regr3D_t_ScaleShiftInv(norm_mode=False, gt_scale=True) followed by launch.py:
// pred_cam1 / gt_cam1 hold 3 floats per pixel of all views (in the first predicted / GT camera
// frame), valid one byte per pixel (the GT depth > 0). Over the valid pixels: z -= lower median of
// z (each cloud its own); pred *= gt_scale / clip(pred_scale, 1e-3, 1e3) where scale = lower
// median of |p - c| and c the per-axis lower median; z += gt_shift_z for both; both mapped by
// gt_first_pose (the first GT camera's cam-to-world). Error when no pixel is valid.
NormalizedClouds NormalizeScaleShift(const std::vector<float>& pred_cam1,
                                     const std::vector<float>& gt_cam1,
                                     const std::vector<uint8_t>& valid, const Pose& gt_first_pose);

struct ReconstructionOptions {
  bool icp = true;
  // Open3D registration_icp(max_correspondence_distance): 0.1 in Test3R's 7Scenes / NRGBD units
  // (metres), 100 for DTU's millimetres.
  double icp_threshold = 0.1;
  // Open3D's ICPConvergenceCriteria defaults.
  int icp_max_iteration = 30;
  double icp_relative_fitness = 1e-6;
  double icp_relative_rmse = 1e-6;
  int normal_knn = 30;  // Open3D's estimate_normals() default (KDTreeSearchParamKNN, fast)
};

struct ReconstructionMetrics {
  double acc = 0, acc_med = 0;    // pred -> nearest GT distance, mean / median
  double comp = 0, comp_med = 0;  // GT -> nearest pred distance
  double nc1 = 0, nc1_med = 0;    // |<n_gt[nn(pred)], n_pred>|
  double nc2 = 0, nc2_med = 0;    // |<n_gt, n_pred[nn(gt)]>|
  double nc = 0, nc_med = 0;      // (nc1 + nc2) / 2: the table's NC, as the official evaluation
  double icp_fitness = 0, icp_inlier_rmse = 0;
  Pose icp_transform = IdentityPose();  // applied to pred before the metrics
  size_t pred_points = 0, gt_points = 0;

  // The ten metrics of the tables, summaries and `test3r metrics --json`, with their names there,
  // in that order: acc, acc_med, comp, comp_med, nc1, nc1_med, nc2, nc2_med, nc, nc_med.
  static constexpr size_t kNumTableMetrics = 10;
  static const std::array<const char*, kNumTableMetrics> kTableMetricNames;
  std::array<double*, kNumTableMetrics> TableMetrics() {
    return {&acc, &acc_med, &comp, &comp_med, &nc1, &nc1_med, &nc2, &nc2_med, &nc, &nc_med};
  }
  std::array<double, kNumTableMetrics> TableMetrics() const {
    return {acc, acc_med, comp, comp_med, nc1, nc1_med, nc2, nc2_med, nc, nc_med};
  }
};

// What the metrics were computed from, for inspection and parity tests.
struct ReconstructionDetail {
  std::vector<Point3> pred_after_icp;
  std::vector<Point3> pred_normals;  // unoriented (the sign is arbitrary)
  std::vector<Point3> gt_normals;
};

// ICP (optional) then the metrics; no normalisation. Error when either cloud is empty.
ReconstructionMetrics EvaluateReconstruction(const std::vector<Point3>& pred,
                                             const std::vector<Point3>& gt,
                                             const ReconstructionOptions& options = {},
                                             ReconstructionDetail* detail = nullptr);

// ---- multi-view depth ----

struct DepthOptions {
  bool median_alignment = true;  // pred *= median(gt) / median(pred) over the evaluated pixels
  double clip_min = 0.1;         // RobustMVD clips the (aligned) prediction to [0.1, 100]
  double clip_max = 100;
  double inlier_threshold = 1.03;
};

struct DepthMetrics {
  double absrel = 0;        // mean |pred - gt| / gt, percent
  double inlier_ratio = 0;  // share of pixels with max(pred / gt, gt / pred) < threshold, percent
  double scale = 1;         // the median-alignment factor applied (1 without alignment)
  size_t pixels = 0;        // evaluated pixels
};

// pred and gt have one value per pixel; pixels with gt <= 0 (or not finite) and, where
// `evaluated` is not empty, those whose byte is 0 are left out. All values NaN when no pixel is
// left (RobustMVD's behaviour).
DepthMetrics EvaluateDepth(const std::vector<float>& pred, const std::vector<float>& gt,
                           const std::vector<uint8_t>& evaluated = {},
                           const DepthOptions& options = {});

// ---- per-view depth of a 3D reconstruction ----

struct ViewDepthMetrics {
  double abs_rel = 0;     // mean |pred - gt| / gt, a fraction (not percent)
  double delta_1_25 = 0;  // share of pixels with max(pred / gt, gt / pred) < 1.25
  double tau_1_03 = 0;    // the same below 1.03 (Table 2's inlier ratio, as a fraction)
  size_t pixels = 0;      // valid ground-truth pixels

  // Their names in the scene / summary JSON and results.csv, in this order.
  static constexpr size_t kNumMetrics = 3;
  static const std::array<const char*, kNumMetrics> kNames;
  std::array<double, kNumMetrics> Values() const { return {abs_rel, delta_1_25, tau_1_03}; }
};

// One view: pred *= median(gt) / median(pred) over the valid ground-truth pixels (gt > 0 and
// finite), no clipping, then the metrics over those pixels (EvaluateDepth's conventions for
// non-finite values). All NaN when no pixel is valid. A constant prediction scores what a
// constant depth equal to the ground truth's median does: the "no skill" reference.
ViewDepthMetrics EvaluateViewDepth(const std::vector<float>& pred, const std::vector<float>& gt);

// The mean of each metric over the views (or scenes) where it is finite (NaN when none is);
// pixels is the total.
ViewDepthMetrics MeanViewDepth(const std::vector<ViewDepthMetrics>& views);

}  // namespace test3r::eval
