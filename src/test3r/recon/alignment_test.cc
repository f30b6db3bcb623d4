// The alignment stage of the pipeline against upstream on the ga_synthetic fixture: the MST init
// with OpenCV's PnP, the full global alignment through Reconstruct (which picks the PnP solver and
// the pair viewer), and against the synthetic ground truth.

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <chrono>
#include <cmath>
#include <cstdio>

#include "test3r/align/alignment_testing.h"
#include "test3r/align/geometry.h"
#include "test3r/align/global_aligner.h"
#include "test3r/pose/pnp.h"
#include "test3r/recon/reconstruct.h"

namespace test3r::recon {
namespace {

using namespace test3r::align;           // NOLINT
using namespace test3r::align::testing;  // NOLINT

TEST_F(GaFixture, MstInitWithOpenCvPnpMatchesUpstream) {
  GlobalAlignOptions opt;
  opt.schedule = "cosine";
  opt.pnp = pose::OpenCvPnpSolver();
  GlobalAligner ga(GaInputs(f()), opt);
  const MstResult mst = ga.InitMst();
  EXPECT_EQ(mst.posed_by_pnp, (std::vector<bool>{true, false, false, false}));
  const double mst_pose_err = MaxAbsDiff(mst.poses, f().at("cosine.mst.im_poses"));
  const double pose_err = MaxAbsDiff(ga.ImPoses(), f().at("cosine.init.im_poses"));
  const double focal_err = MaxRelDiff(ga.Focals(), f().at("cosine.init.focals"));
  const double depth_err =
      MaxRelDiff(torch::stack(ga.Depthmaps()), f().at("cosine.init.depthmaps"));
  const double loss = ga.Loss().item<double>();
  const double loss_err = std::abs(loss / f().at("cosine.init.loss").item<double>() - 1);
  const double pw_err = MaxAbsDiff(ga.PwPoses(), f().at("cosine.init.pw_poses"));
  std::printf(
      "MST init: mst pose err %.2e, pose err %.2e (tol 1e-4 abs), focal rel %.2e, depth "
      "rel %.2e, loss rel %.2e (tol 1e-4), pw pose err %.2e\n",
      mst_pose_err, pose_err, focal_err, depth_err, loss_err, pw_err);
  EXPECT_LE(mst_pose_err, 1e-4);
  EXPECT_LE(pose_err, 1e-4);
  EXPECT_LE(focal_err, 1e-4);
  EXPECT_LE(depth_err, 1e-4);
  EXPECT_LE(loss_err, 1e-4);
  EXPECT_LE(pw_err, 1e-4);
}

TEST_F(GaFixture, FullAlignmentMatchesUpstreamAndGroundTruth) {
  const at::Tensor gt = f().at("gt.poses");
  const double gt_extent = Extent(f().at("gt.pts3d_world"));
  // float32 is the parity run; the compact store (the default) meets the same tolerances.
  for (const std::string storage : {"float32", "compact"}) {
    for (const std::string run : {"cosine", "linear"}) {
      const auto start = std::chrono::steady_clock::now();
      ReconstructOptions options;
      options.align.schedule = run;
      options.pair_storage = storage;
      const Scene scene = Reconstruct(nullptr, {{}, {}, GaInputs(f())}, options).scene;
      const double secs =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const double extent = Extent(f().at(run + ".final.pts3d"));
      const CameraErrors err = CompareCameras(scene.poses_c2w, f().at(run + ".final.im_poses"));
      const double focal_err = MaxRelDiff(scene.focals, f().at(run + ".final.focals"));
      const double ref_loss = f().at(run + ".final_loss_returned").item<double>();
      const double loss_err = std::abs(scene.final_loss / ref_loss - 1);
      const CameraErrors gt_err = CompareCamerasSim3(scene.poses_c2w, gt);
      std::printf(
          "%s %s full GA (%.2f s incl. init): centre err %.2e of extent (tol 5e-3), rot %.4f "
          "deg (tol 0.3), focal rel %.2e (tol 5e-3), loss %.8g vs %.8g rel %.2e (tol 1e-2); "
          "vs GT after Sim3: centre %.2e of extent (tol 2e-2), rot %.3f deg (tol 1)\n",
          storage.c_str(), run.c_str(), secs, err.max_center / extent, err.max_rot_deg, focal_err,
          scene.final_loss, ref_loss, loss_err, gt_err.max_center / gt_extent, gt_err.max_rot_deg);
      EXPECT_LE(err.max_center, 5e-3 * extent) << run << " " << storage;
      EXPECT_LE(err.max_rot_deg, 0.3) << run << " " << storage;
      EXPECT_LE(focal_err, 5e-3) << run << " " << storage;
      EXPECT_LE(loss_err, 0.01) << run << " " << storage;
      EXPECT_LE(gt_err.max_center, 0.02 * gt_extent) << run << " " << storage;
      EXPECT_LE(gt_err.max_rot_deg, 1.0) << run << " " << storage;
      // GT focal is 60.
      EXPECT_NEAR(scene.focals.mean().item<double>() / f().at("gt.focal").item<double>(), 1.0,
                  0.01);
    }
  }
}

TEST_F(GaFixture, PairViewerForTwoImagesOptimiserForMore) {
  const ReconstructResult two = Reconstruct(nullptr, {{}, {}, GaInputs(f(), {0, 6})}, {});
  EXPECT_TRUE(two.used_pair_viewer);
  const Scene& scene = two.scene;
  EXPECT_EQ(scene.final_loss, 0.0);  // no optimisation
  EXPECT_LT(MaxAbsDiff(scene.poses_c2w, f().at("pairviewer.im_poses")), 1e-4);
  // Three images: the optimiser (few iterations here).
  ReconstructOptions opt;
  opt.align.niter = 5;
  const Scene three = Reconstruct(nullptr, {{}, {}, GaInputs(f(), {0, 1, 2, 6, 7, 8})}, opt).scene;
  EXPECT_EQ(three.loss_curve.size(), 5u);
  EXPECT_EQ(three.poses_c2w.size(0), 3);
}

}  // namespace
}  // namespace test3r::recon
