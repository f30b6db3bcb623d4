#pragma once

// DUSt3R's PairViewer (dust3r/cloud_opt/pair_viewer.py): the scene of ONE image pair read directly
// off the two symmetric predictions, without optimisation.

#include <array>

#include "test3r/align/global_aligner.h"

namespace test3r::pose {

struct PairViewerOptions {
  double min_conf_thr = 3;        // PnP pixels: im_conf > min_conf_thr (also the output masks)
  int pnp_iterations = 100;       // RANSAC iterations (upstream hard-codes 100 here)
  double reprojection_error = 5;  // pixels
};

struct PairViewerResult {
  align::Scene scene;  // final_loss is 0 and loss_curve empty (nothing is optimised)
  // mean(conf_i) * mean(conf_j) of the edges (0, 1) and (1, 0); the larger picks the reference
  // camera (the world frame is the first camera of that edge).
  std::array<double, 2> edge_scores = {0, 0};
};

// pairs: exactly the two edges (0, 1) and (1, 0), in either order. For each image i: focal by
// Weiszfeld on pred_i of edge (i, 1-i) with principal point (W/2, H/2); pose of camera i in camera
// (1-i)'s frame by SQPnP-RANSAC of pred_j of edge (1-i, i) against image i's pixels (identity when
// PnP fails). Depths: the reference edge's pred_i z, and the other view's points moved into its own
// camera.
PairViewerResult PairViewer(const align::PairPredictions& pairs,
                            const PairViewerOptions& options = {});

}  // namespace test3r::pose
