#include "test3r/pose/pair_viewer.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "test3r/align/alignment_testing.h"
#include "test3r/align/geometry.h"
#include "test3r/io/safetensors.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace test3r::pose {
namespace {

using namespace test3r::align::testing;  // NOLINT

// Camera 1 in camera 0's frame.
at::Tensor Relative(const at::Tensor& poses) {
  const at::Tensor p = poses.to(at::kDouble).cpu();
  return torch::linalg_inv(p[0]).mm(p[1]);
}

double AngleDeg(const at::Tensor& a, const at::Tensor& b) {
  const double c = (a.dot(b) / (a.norm() * b.norm())).item<double>();
  return std::acos(std::clamp(c, -1.0, 1.0)) * 180 / M_PI;
}

TEST(PairViewer, MatchesUpstream) {
  TEST3R_REQUIRE_FIXTURES();
  at::set_num_threads(1);
  const io::TensorFile f = io::LoadSafetensors(GaFixturePath());
  // Edges (1, 0) and (0, 1) of the fixture's complete graph, as upstream's 2-image subset.
  const align::PairPredictions pairs = GaInputs(f, {0, 6});
  ASSERT_EQ(pairs.edges[0], (align::Edge{1, 0}));
  ASSERT_EQ(pairs.edges[1], (align::Edge{0, 1}));
  const PairViewerResult res = PairViewer(pairs);
  const align::Scene& scene = res.scene;

  const at::Tensor ref_scores = f.at("pairviewer.conf_edge_scores");
  EXPECT_NEAR(res.edge_scores[0] / ref_scores[0].item<double>(), 1.0, 1e-5);
  EXPECT_NEAR(res.edge_scores[1] / ref_scores[1].item<double>(), 1.0, 1e-5);

  const at::Tensor rel = Relative(scene.poses_c2w);
  const at::Tensor ref_rel = Relative(f.at("pairviewer.im_poses"));
  const double rot_err = align::RotationAngleDeg(rel, ref_rel);
  const double dir_err =
      AngleDeg(rel.narrow(0, 0, 3).select(1, 3), ref_rel.narrow(0, 0, 3).select(1, 3));
  const double focal_err = MaxRelDiff(scene.focals, f.at("pairviewer.focals"));
  const double pose_err = MaxAbsDiff(scene.poses_c2w, f.at("pairviewer.im_poses"));
  const double depth_err = MaxRelDiff(torch::stack(scene.depthmaps), f.at("pairviewer.depthmaps"));
  const double pts_err = MaxAbsDiff(torch::stack(scene.pts3d), f.at("pairviewer.pts3d"));
  // Against the ground truth (relative pose of GT cameras 0 and 1).
  const at::Tensor gt_rel = Relative(f.at("gt.poses").narrow(0, 0, 2));
  const double gt_rot = align::RotationAngleDeg(rel, gt_rel);
  const double gt_dir =
      AngleDeg(rel.narrow(0, 0, 3).select(1, 3), gt_rel.narrow(0, 0, 3).select(1, 3));
  std::printf(
      "pair viewer: rel rot err %.4f deg (tol 0.1), trans dir err %.4f deg (tol 0.5), "
      "focal rel %.2e (tol 5e-3), pose abs %.2e, depth rel %.2e, pts abs %.2e; vs GT: rot "
      "%.4f deg, dir %.4f deg\n",
      rot_err, dir_err, focal_err, pose_err, depth_err, pts_err, gt_rot, gt_dir);
  EXPECT_LE(rot_err, 0.1);
  EXPECT_LE(dir_err, 0.5);
  EXPECT_LE(focal_err, 5e-3);
  EXPECT_LT(MaxAbsDiff(scene.principal_points, f.at("pairviewer.principal_points")), 1e-6);
  EXPECT_EQ(scene.final_loss, 0.0);  // nothing optimised; upstream's NaN is not exported
  EXPECT_TRUE(scene.loss_curve.empty());
  ASSERT_EQ(scene.masks.size(), 2u);
  EXPECT_EQ(scene.pts3d[1].sizes(), (std::vector<int64_t>{48, 64, 3}));
}

TEST(PairViewer, RejectsOtherGraphs) {
  TEST3R_REQUIRE_FIXTURES();
  const io::TensorFile f = io::LoadSafetensors(GaFixturePath());
  EXPECT_THROW(PairViewer(GaInputs(f, {0, 1})), Error);
  EXPECT_THROW(PairViewer(GaInputs(f)), Error);
}

}  // namespace
}  // namespace test3r::pose
