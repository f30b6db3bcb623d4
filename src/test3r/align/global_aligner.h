#pragma once

// DUSt3R's global alignment (dust3r/cloud_opt: PointCloudOptimizer + init_im_poses), in LibTorch.
//
// Parametrisation (the raw parameters, upstream names and layouts, n images, E edges, A = the
// largest H*W; smaller images are zero-padded to A):
//   pw_poses     [E, 8]  (qx, qy, qz, qw, t'x, t'y, t'z, log s): pairwise pose of edge e is
//                        [[scale_e R(q/|q|), scale_e signed_expm1(t')], [0, 1]] with
//                        scale_e = exp(log s_e) * exp(log(base_scale) - mean(log s)) (the second
//                        factor only while the pairwise scale is normalised, i.e. no known poses)
//   pw_adaptors  [E, 2]  per-edge (xy, z) scale adaptation exp((a - mean a) / pw_break), frozen
//                        at 0 unless allow_pw_adaptors
//   im_poses     [n, 7]  cam-to-world [[R(q/|q|), signed_expm1(t')], [0, 1]]
//   im_depthmaps [n, A]  log(depth), row-major
//   im_focals    [n, 1]  focal_break * log(f)
//   im_pp        [n, 2]  principal point = (W/2, H/2) + 10 * im_pp, frozen unless optimize_pp
// Loss = sum_e sum_pix w_i * d(X_i, P_e pred_i) / sum_e H_i W_i + (same for j), w = conf_trf(conf),
// d = l1 (Euclidean norm) or l2 (squared), X = the points of the depth maps in the world.

#include <ATen/core/Tensor.h>

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "test3r/align/pair_predictions.h"
#include "test3r/align/scene_graph.h"

namespace test3r::align {

// A perspective-n-point problem (init_im_poses.fast_pnp): find the camera whose pixel (u, v) =
// (col, row) sees pts3d[row, col], over the pixels where mask is true, with K = [[f, 0, cx], [0, f,
// cy], [0, 0, 1]] and no distortion.
struct PnpProblem {
  at::Tensor pts3d;               // [H, W, 3] float32 CPU
  at::Tensor mask;                // [H, W] bool CPU
  std::optional<double> focal;    // fixed focal; unset: try upstream's 21 tentative focals
  double cx = 0, cy = 0;          // principal point
  int iterations = 10;            // RANSAC iterations (upstream niter_PnP)
  double reprojection_error = 5;  // RANSAC inlier threshold, pixels
  // The view in its own camera frame [H, W, 3] and its confidence [H, W] (the best edge that
  // predicts it; undefined when none does), for solvers that register rather than sample.
  at::Tensor own_pts3d, own_conf;
};
struct PnpResult {
  double focal = 0;
  at::Tensor cam_to_world;  // [4, 4] float32 CPU: camera pose in the frame of pts3d
};
// Returns nullopt when it fails. Upstream uses cv2.solvePnPRansac (SQPNP); test3r::pose provides
// it (pose/pnp.h) since this library does not link OpenCV.
using PnpSolver = std::function<std::optional<PnpResult>(const PnpProblem&)>;

// A LibTorch stand-in for builds without OpenCV: registers the view's own camera-frame
// prediction onto the points (weighted Umeyama, no RANSAC). Not upstream's behaviour.
PnpSolver RegistrationPnpSolver();

// Called after every optimisation step with the 0-based iteration and the loss it evaluated.
using ProgressCallback = std::function<void(int iteration, double loss)>;

// One struct holds upstream's constants (global_aligner(...) + compute_global_alignment(...)).
struct GlobalAlignOptions {
  // global_alignment_loop
  int niter = 300;
  double lr = 0.01;
  std::string schedule = "cosine";  // "cosine" or "linear"
  double lr_min = 1e-6;
  double adam_beta1 = 0.9;
  double adam_beta2 = 0.9;
  double adam_eps = 1e-8;
  // initialisation: "mst" (minimum spanning tree), "known_poses" (needs known_poses and
  // known_focals) or "none" (random, as upstream's constructor)
  std::string init = "mst";
  int niter_pnp = 10;
  // BasePCOptimizer / PointCloudOptimizer
  std::string dist = "l1";   // "l1" (norm) or "l2" (squared norm)
  std::string conf = "log";  // confidence -> weight: "log", "sqrt", "m1", "id" / "none"
  double min_conf_thr = 3;   // masks: im_conf > min_conf_thr (and PnP pixels)
  double base_scale = 0.5;
  double pw_break = 20;
  double focal_break = 20;
  bool optimize_pp = false;
  bool allow_pw_adaptors = false;
  // Known quantities (upstream preset_pose / preset_focal / preset_principal_point), for all
  // images at once or not at all; a known quantity is not optimised.
  at::Tensor known_poses;   // [n, 4, 4] cam-to-world
  at::Tensor known_focals;  // [n] pixels
  at::Tensor known_pp;      // [n, 2] pixels
  // Focal priors [n] pixels (e.g. from EXIF), 0 = none: a prior replaces the spanning tree's
  // estimate as the initial focal (and is the focal of its PnP); with fix_focal_priors the focals
  // that have one are not optimised and the others are. Ignored with known_focals.
  at::Tensor focal_priors;
  bool fix_focal_priors = false;
  // Poses the views the spanning tree leaves unposed (and every edge for init "known_poses");
  // an Error when needed and unset. recon::Reconstruct sets OpenCV's, as upstream.
  PnpSolver pnp;
  uint64_t seed = 0;  // random initial values (overwritten by any init but "none")
  // TuneMallocForTensorLoops (util/memory.h) before the loop; off leaves malloc untouched.
  bool tune_malloc = true;
};

// The aligned scene, all on the device of the predictions.
struct Scene {
  at::Tensor poses_c2w;               // [n, 4, 4]
  at::Tensor focals;                  // [n]
  at::Tensor principal_points;        // [n, 2]
  std::vector<at::Tensor> depthmaps;  // [H_i, W_i]
  std::vector<at::Tensor> pts3d;      // [H_i, W_i, 3] world
  std::vector<at::Tensor> conf;       // [H_i, W_i] im_conf: max over the edges' raw confidences
  std::vector<at::Tensor> masks;      // [H_i, W_i] bool: conf > min_conf_thr
  double final_loss = 0;              // what compute_global_alignment returns (last loss_curve)
  std::vector<double> loss_curve;     // loss evaluated before each step
};

// What the spanning-tree stage produced (before init_from_pts3d's scale normalisation).
struct MstResult {
  std::vector<Edge> edges;         // tree edges in processing order (first = strongest)
  std::vector<double> focals;      // [n] Weiszfeld estimates (with upstream's quirk)
  at::Tensor poses;                // [n, 4, 4] cam-to-world
  std::vector<at::Tensor> pts3d;   // [H_i, W_i, 3] world points of every view
  std::vector<bool> posed_by_pnp;  // views posed by the PnP fallback
};

class GlobalAligner {
 public:
  GlobalAligner(const PairPredictions& pairs, const GlobalAlignOptions& options);
  ~GlobalAligner();
  GlobalAligner(const GlobalAligner&) = delete;
  GlobalAligner& operator=(const GlobalAligner&) = delete;

  int num_images() const;
  int num_edges() const;
  const std::vector<Edge>& edges() const;
  const std::vector<std::pair<int64_t, int64_t>>& image_shapes() const;  // (H, W)
  const GlobalAlignOptions& options() const;

  // Initialisation as options().init says (nothing for "none").
  void Init();
  MstResult InitMst();    // init_minimum_spanning_tree: minimum_spanning_tree + init_from_pts3d
  void InitKnownPoses();  // init_from_known_poses

  // The differentiable loss at the current raw parameters (upstream forward()).
  at::Tensor Loss() const;
  // One global_alignment_iter: lr from the schedule, zero grads, loss, backward, Adam step.
  // Returns the loss evaluated before the step.
  double Step(int iteration);
  // The whole loop (niter Steps); returns the last loss (compute_global_alignment's value).
  double Optimize(const ProgressCallback& progress = {});
  static double LearningRate(const std::string& schedule, int iteration, int niter, double lr,
                             double lr_min);

  // Raw parameters by upstream name: pw_poses, pw_adaptors, im_poses, im_depthmaps, im_focals,
  // im_pp. SetRaw copies values in (shapes must match).
  at::Tensor Raw(const std::string& name) const;
  void SetRaw(const std::string& name, const at::Tensor& value);
  std::vector<std::string> TrainableNames() const;
  // d loss / d raw for the trainable parameters, at the current parameters.
  std::map<std::string, at::Tensor> Gradients() const;
  // One Adam update of the trainable parameters with the given gradients and learning rate.
  void AdamStep(const std::map<std::string, at::Tensor>& grads, double lr);

  // Derived quantities (detached).
  at::Tensor ImPoses() const;          // [n, 4, 4] cam-to-world
  at::Tensor Focals() const;           // [n]
  at::Tensor PrincipalPoints() const;  // [n, 2]
  std::vector<at::Tensor> Depthmaps() const;
  std::vector<at::Tensor> Pts3d() const;
  at::Tensor PwPoses() const;   // [E, 4, 4] scaled (rotation and translation rows)
  at::Tensor PwScales() const;  // [E]
  std::vector<at::Tensor> ImConf() const;
  std::vector<at::Tensor> Masks() const;
  const std::vector<double>& loss_curve() const;
  Scene GetScene() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Builds the aligner, initialises it and optimises it.
Scene GlobalAlign(const PairPredictions& pairs, const GlobalAlignOptions& options,
                  const ProgressCallback& progress = {});

}  // namespace test3r::align
