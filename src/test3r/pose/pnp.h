#pragma once

// OpenCV-backed PnP for the global alignment (upstream init_im_poses.fast_pnp).

#include <optional>

#include "test3r/align/global_aligner.h"

namespace test3r::pose {

// cv::solvePnPRansac with SOLVEPNP_SQPNP, problem.iterations RANSAC iterations and
// problem.reprojection_error pixels, no distortion, K = [[f, 0, cx], [0, f, cy], [0, 0, 1]] in
// float32 like upstream. With problem.focal unset, tries upstream's 21 focals geomspace(S/2, 3S,
// 21), S = max(H, W), and keeps the one with the most inliers. Returns the cam-to-world pose (the
// inverse of the solved world-to-camera [R | t], computed in float32 as upstream) and the focal, or
// nullopt when fewer than 4 pixels are selected or every solve fails.
std::optional<align::PnpResult> SolvePnpRansac(const align::PnpProblem& problem);

// SolvePnpRansac as an align::PnpSolver, to set GlobalAlignOptions::pnp.
align::PnpSolver OpenCvPnpSolver();

}  // namespace test3r::pose
