// OpenCV's PnP-RANSAC (upstream's fast_pnp) on the ga_synthetic fixture's ground truth.

#include "test3r/pose/pnp.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "test3r/align/alignment_testing.h"

namespace test3r::pose {
namespace {

using namespace test3r::align::testing;  // NOLINT

TEST_F(GaFixture, PnpRecoversAKnownCamera) {
  // GT world points of view 1 seen by GT camera 1: PnP must return that camera.
  const at::Tensor pts = f().at("gt.pts3d_world")[1];
  align::PnpProblem problem;
  problem.pts3d = pts;
  problem.mask = torch::ones({pts.size(0), pts.size(1)}, torch::kBool);
  problem.focal = 60.0;
  problem.cx = 32;
  problem.cy = 24;
  const auto res = SolvePnpRansac(problem);
  ASSERT_TRUE(res.has_value());
  EXPECT_LT(MaxAbsDiff(res->cam_to_world, f().at("gt.poses")[1]), 1e-3);
  // Unknown focal: upstream's 21 tentative focals; 60 lies between two of them.
  problem.focal.reset();
  const auto guess = SolvePnpRansac(problem);
  ASSERT_TRUE(guess.has_value());
  EXPECT_GT(guess->focal, 30);
  EXPECT_LT(guess->focal, 192);
  // Fewer than 4 points: no solution.
  problem.mask = torch::zeros({pts.size(0), pts.size(1)}, torch::kBool);
  problem.mask[0][0] = true;
  EXPECT_FALSE(SolvePnpRansac(problem).has_value());
}

}  // namespace
}  // namespace test3r::pose
