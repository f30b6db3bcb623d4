#pragma once

#include "test3r/align/global_aligner.h"

namespace test3r::align {

// Upstream BasePCOptimizer.clean_pointcloud: for every ordered pair of views (i, j), the points of
// view i that project inside view j in front of view j's depth map (depth < (1 - tol) * depth_j at
// the rounded pixel) while being less confident than view j's pixel there get their confidence
// clipped to at most bad_conf. The views are visited in order and the confidences updated in place
// as upstream does. Then scene.masks = scene.conf > min_conf_thr.
void CleanPointcloud(Scene& scene, double min_conf_thr, double tol = 0.001, double bad_conf = 0);

}  // namespace test3r::align
