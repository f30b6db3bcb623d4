// Parity of the optimiser with upstream's PointCloudOptimizer on the ga_synthetic fixture. The
// MST initialisation needs OpenCV's PnP for one view, so the full init parity lives in the recon
// tests (recon/alignment_test.cc, through Reconstruct); here the optimiser starts from upstream's
// saved raw parameters.

#include "test3r/align/global_aligner.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <chrono>
#include <cstdio>

#include "test3r/align/alignment_testing.h"
#include "test3r/align/geometry.h"
#include "test3r/align/synthetic_scene.h"
#include "test3r/io/safetensors.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace test3r::align {
namespace {

using namespace test3r::align::testing;  // NOLINT

// This binary has no OpenCV: views that need PnP get the LibTorch stand-in, chosen explicitly.
GlobalAlignOptions RunOptions(const std::string& schedule) {
  GlobalAlignOptions opt;
  opt.schedule = schedule;
  opt.pnp = RegistrationPnpSolver();
  return opt;
}

TEST_F(GaFixture, LossAtSavedParameters) {
  GlobalAligner ga(GaInputs(f()), RunOptions("cosine"));
  EXPECT_EQ(ga.num_images(), 4);
  EXPECT_EQ(ga.num_edges(), 12);
  EXPECT_EQ(ga.TrainableNames(),
            (std::vector<std::string>{"pw_poses", "im_poses", "im_depthmaps", "im_focals"}));
  for (const std::string stage : {"init", "after_step1", "final"}) {
    LoadRaw(ga, f(), "cosine." + stage + ".");
    const double loss = ga.Loss().item<double>();
    const double ref = f().at("cosine." + stage + ".loss").item<double>();
    std::printf("loss at %s: %.8g vs upstream %.8g (rel %.2e)\n", stage.c_str(), loss, ref,
                std::abs(loss / ref - 1));
    EXPECT_NEAR(loss / ref, 1.0, 1e-4) << stage;
    // The derived quantities at the same parameters.
    EXPECT_LT(MaxAbsDiff(ga.ImPoses(), f().at("cosine." + stage + ".im_poses")), 1e-5) << stage;
    EXPECT_LT(MaxRelDiff(ga.PwScales(), f().at("cosine." + stage + ".pw_scales")), 1e-5) << stage;
    EXPECT_LT(MaxAbsDiff(ga.PwPoses(), f().at("cosine." + stage + ".pw_poses")), 1e-5) << stage;
    EXPECT_LT(MaxRelDiff(ga.Focals(), f().at("cosine." + stage + ".focals")), 1e-6) << stage;
    EXPECT_LT(MaxRelDiff(torch::stack(ga.Depthmaps()), f().at("cosine." + stage + ".depthmaps")),
              1e-6)
        << stage;
    EXPECT_LT(MaxAbsDiff(torch::stack(ga.Pts3d()), f().at("cosine." + stage + ".pts3d")), 1e-5)
        << stage;
  }
}

TEST_F(GaFixture, GradientsMatchUpstream) {
  GlobalAligner ga(GaInputs(f()), RunOptions("cosine"));
  struct Stage {
    std::string name;
    double tol;
  };
  for (const Stage& stage : {Stage{"init", 1e-3}, Stage{"after_step1", 1e-4}}) {
    LoadRaw(ga, f(), "cosine." + stage.name + ".");
    const auto grads = ga.Gradients();
    ASSERT_EQ(grads.size(), 4u);
    for (const auto& [name, g] : grads) {
      const at::Tensor ref = f().at("cosine." + stage.name + ".grad." + name);
      const double err = MaxAbsDiff(g, ref) / MaxAbs(ref);
      std::printf("grad %s at %s: max err / max|g| = %.2e (tol %.0e)\n", name.c_str(),
                  stage.name.c_str(), err, stage.tol);
      EXPECT_LE(err, stage.tol) << name << " at " << stage.name;
    }
  }
}

TEST_F(GaFixture, OneAdamStepFromSavedState) {
  for (const std::string run : {"cosine", "linear"}) {
    GlobalAligner ga(GaInputs(f()), RunOptions(run));
    LoadRaw(ga, f(), run + ".init.");
    std::map<std::string, at::Tensor> grads;
    for (const std::string& name : ga.TrainableNames())
      grads[name] = f().at(run + ".init.grad." + name);
    const double lr = f().at(run + ".lr_curve")[0].item<double>();
    EXPECT_DOUBLE_EQ(GlobalAligner::LearningRate(run, 0, 300, 0.01, 1e-6), 0.01);
    ga.AdamStep(grads, lr);
    for (const char* name : kRawNames) {
      const at::Tensor ours = ga.Raw(name), ref = f().at(run + ".after_step1.raw." + name);
      const at::Tensor diff = (ours.to(at::kDouble) - ref.to(at::kDouble)).abs();
      const double rel = (diff / ref.to(at::kDouble).abs().clamp_min(1e-30)).max().item<double>();
      const double abs_err = diff.max().item<double>();
      std::printf("adam %s %s: max abs %.2e, max rel %.2e\n", run.c_str(), name, abs_err, rel);
      EXPECT_TRUE((diff <= 1e-6 * ref.to(at::kDouble).abs()).all().item<bool>()) << name;
    }
  }
}

TEST_F(GaFixture, LearningRateCurves) {
  for (const std::string run : {"cosine", "linear"}) {
    const at::Tensor ref = f().at(run + ".lr_curve").to(at::kDouble);
    double worst = 0;
    for (int k = 0; k < 300; ++k) {
      const double lr = GlobalAligner::LearningRate(run, k, 300, 0.01, 1e-6);
      worst = std::max(worst, std::abs(lr / ref[k].item<double>() - 1));
    }
    EXPECT_LT(worst, 1e-6) << run;  // the fixture stores float32
  }
}

// 300 iterations from upstream's saved initial raw parameters.
TEST_F(GaFixture, OptimisationFromSavedInitMatchesUpstream) {
  for (const std::string run : {"cosine", "linear"}) {
    GlobalAligner ga(GaInputs(f()), RunOptions(run));
    LoadRaw(ga, f(), run + ".init.");
    const auto start = std::chrono::steady_clock::now();
    int calls = 0;
    const double loss = ga.Optimize([&](int, double) { ++calls; });
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(calls, 300);
    const double ref_loss = f().at(run + ".final_loss_returned").item<double>();
    const CameraErrors err = CompareCameras(ga.ImPoses(), f().at(run + ".final.im_poses"));
    const double extent = Extent(f().at(run + ".final.pts3d"));
    const double focal_err = MaxRelDiff(ga.Focals(), f().at(run + ".final.focals"));
    const at::Tensor curve = torch::tensor(ga.loss_curve(), torch::kFloat64);
    const double curve0 =
        std::abs(ga.loss_curve()[0] / f().at(run + ".loss_curve")[0].item<double>() - 1);
    std::printf(
        "%s from saved init: %.1f it/s, loss %.8g vs %.8g (rel %.2e), centre err %.2e of "
        "extent %.3f, rot err %.4f deg, focal rel err %.2e, first-loss rel %.1e\n",
        run.c_str(), 300 / secs, loss, ref_loss, std::abs(loss / ref_loss - 1),
        err.max_center / extent, extent, err.max_rot_deg, focal_err, curve0);
    EXPECT_NEAR(loss / ref_loss, 1.0, 0.01) << run;
    EXPECT_LE(err.max_center, 5e-3 * extent) << run;
    EXPECT_LE(err.max_rot_deg, 0.3) << run;
    EXPECT_LE(focal_err, 5e-3) << run;
    EXPECT_LT(curve0, 1e-4);
    const GlobalAlignOptions& opt = ga.options();
    const Scene scene = ga.GetScene();
    EXPECT_EQ(scene.final_loss, loss);
    EXPECT_EQ(scene.loss_curve.size(), static_cast<size_t>(opt.niter));
    EXPECT_EQ(scene.poses_c2w.sizes(), (std::vector<int64_t>{4, 4, 4}));
    EXPECT_EQ(scene.pts3d[0].sizes(), (std::vector<int64_t>{48, 64, 3}));
    EXPECT_EQ(scene.masks[0].scalar_type(), at::kBool);
  }
}

// The spanning-tree stage without OpenCV: the tree, the focals (with upstream's quirk) and the
// poses the tree sets are upstream's; the one view the tree leaves unposed (0) goes through the
// LibTorch stand-in instead of PnP, so it is only checked loosely here (exactly in the pose tests).
TEST_F(GaFixture, SpanningTreeWithoutOpenCv) {
  GlobalAligner ga(GaInputs(f()), RunOptions("cosine"));
  const MstResult mst = ga.InitMst();
  const at::Tensor ref_edges = f().at("cosine.mst.edges").to(at::kLong);
  ASSERT_EQ(mst.edges.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(mst.edges[k].first, ref_edges[k][0].item<int64_t>());
    EXPECT_EQ(mst.edges[k].second, ref_edges[k][1].item<int64_t>());
  }
  const at::Tensor ref_focals = f().at("cosine.mst.im_focals");
  const at::Tensor ref_poses = f().at("cosine.mst.im_poses");
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(mst.focals[i] / ref_focals[i].item<double>(), 1.0, 1e-4) << i;
    if (mst.posed_by_pnp[i]) continue;
    EXPECT_LT(MaxAbsDiff(mst.poses[i], ref_poses[i]), 1e-4) << i;
  }
  EXPECT_EQ(mst.posed_by_pnp, (std::vector<bool>{true, false, false, false}));
  const CameraErrors err = CompareCameras(mst.poses, ref_poses);
  std::printf("MST without PnP: max centre err %.2e, rot err %.3f deg (stand-in for view 0)\n",
              err.max_center, err.max_rot_deg);
  EXPECT_LT(err.max_rot_deg, 1.0);
  // The whole init without OpenCV stays close to upstream's.
  const double loss = ga.Loss().item<double>();
  EXPECT_NEAR(loss / f().at("cosine.init.loss").item<double>(), 1.0, 0.05);
}

TEST_F(GaFixture, KnownFocalsAreFrozen) {
  GlobalAlignOptions opt = RunOptions("cosine");
  opt.known_focals = torch::full({4}, 60.0);
  opt.niter = 20;
  GlobalAligner ga(GaInputs(f()), opt);
  EXPECT_EQ(ga.TrainableNames(),
            (std::vector<std::string>{"pw_poses", "im_poses", "im_depthmaps"}));
  ga.Init();
  ga.Optimize();
  EXPECT_LT(MaxRelDiff(ga.Focals(), torch::full({4}, 60.0)), 1e-6);
}

// Focal priors (e.g. EXIF): the initial focal of the images that have one; fixed ones stay
// exactly at the prior while the others are optimised.
TEST_F(GaFixture, FocalPriorsInitialiseOrFixTheirImages) {
  GlobalAlignOptions opt = RunOptions("cosine");
  opt.focal_priors = torch::tensor({0.0, 70.0, 0.0, 55.0}, torch::kFloat64);
  opt.niter = 20;
  {
    GlobalAligner ga(GaInputs(f()), opt);
    ga.Init();
    const at::Tensor init = ga.Focals().to(torch::kFloat64);
    EXPECT_NEAR(init[1].item<double>(), 70.0, 1e-3);
    EXPECT_NEAR(init[3].item<double>(), 55.0, 1e-3);
    ga.Optimize();
    EXPECT_GT(std::abs(ga.Focals()[1].item<double>() - init[1].item<double>()), 1e-4);
  }
  opt.fix_focal_priors = true;
  GlobalAligner ga(GaInputs(f()), opt);
  EXPECT_EQ(ga.TrainableNames()[3], "im_focals");  // the images without a prior still move
  ga.Init();
  const at::Tensor init = ga.Focals().clone();
  ga.Optimize();
  const at::Tensor after = ga.Focals();
  EXPECT_EQ(after[1].item<float>(), init[1].item<float>());
  EXPECT_EQ(after[3].item<float>(), init[3].item<float>());
  EXPECT_NEAR(after[1].item<double>(), 70.0, 1e-3);
  EXPECT_NE(after[0].item<float>(), init[0].item<float>());
  opt.focal_priors = torch::tensor({0.0, -1.0, 0.0, 55.0}, torch::kFloat64);
  EXPECT_THROW(GlobalAligner(GaInputs(f()), opt), Error);
  opt.focal_priors = torch::ones({3});
  EXPECT_THROW(GlobalAligner(GaInputs(f()), opt), Error);
}

TEST_F(GaFixture, KnownPosesFixTheFrame) {
  GlobalAlignOptions opt = RunOptions("cosine");
  const at::Tensor gt = f().at("gt.poses");
  opt.known_poses = gt;
  opt.known_focals = f().at("gt.focal").expand({4}).clone();
  opt.niter = 100;
  GlobalAligner ga(GaInputs(f()), opt);
  EXPECT_EQ(ga.TrainableNames(), (std::vector<std::string>{"pw_poses", "im_depthmaps"}));
  ga.Init();  // mst, then aligned onto the known poses
  ga.Optimize();
  EXPECT_LT(MaxAbsDiff(ga.ImPoses(), gt), 1e-5);
  // With the cameras fixed the depths come out in GT units.
  const at::Tensor ratio = torch::stack(ga.Depthmaps()) / f().at("gt.depthmaps");
  const double med = ratio.median().item<double>();
  std::printf("known poses: median depth ratio to GT %.5f\n", med);
  EXPECT_NEAR(med, 1.0, 0.01);
}

TEST_F(GaFixture, BadInputsAreErrors) {
  PairPredictions pairs = GaInputs(f());
  GlobalAlignOptions opt;
  opt.schedule = "step";
  EXPECT_THROW(GlobalAligner(pairs, opt), Error);
  opt = GlobalAlignOptions();
  opt.known_focals = torch::ones({3});
  EXPECT_THROW(GlobalAligner(pairs, opt), Error);
  PairPredictions missing = GaInputs(f(), {0, 6});  // images 0 and 1 only: fine
  EXPECT_NO_THROW(GlobalAligner(missing, GlobalAlignOptions()));
  PairPredictions gap = GaInputs(f(), {3, 9});  // images 0 and 3: 1 and 2 are in no pair
  EXPECT_THROW(GlobalAligner(gap, GlobalAlignOptions()), Error);
  GlobalAligner ga(pairs, GlobalAlignOptions());
  EXPECT_THROW(ga.Raw("focals"), Error);
  EXPECT_THROW(ga.SetRaw("im_focals", torch::zeros({3, 1})), Error);
}

}  // namespace

// Images of different sizes in one alignment: a synthetic pair of views of a plane, with exact
// predictions; the optimisation must keep the loss at (almost) zero.
TEST(GlobalAlignerSizes, MixedImageSizes) {
  at::set_num_threads(1);
  const std::vector<std::pair<int64_t, int64_t>> shapes = {{24, 32}, {32, 24}, {16, 16}};
  const double f = 30;
  // Cameras looking at the plane z = 3 from slightly different positions (no rotation).
  const std::vector<double> xs = {0.0, 0.2, -0.15};
  std::vector<at::Tensor> cam_pts(3);  // points of view k in camera k
  for (int k = 0; k < 3; ++k) {
    const auto [h, w] = shapes[k];
    cam_pts[k] = DepthmapToPts3d(torch::full({h, w}, 3.0f), f, w / 2.0, h / 2.0);
  }
  PairPredictions pairs;
  for (const Edge& e : MakePairs(3)) {
    const auto [i, j] = e;
    pairs.edges.push_back(e);
    pairs.pts3d_i.push_back(cam_pts[i]);
    // view j in camera i: translate by the centre difference
    at::Tensor shift = torch::zeros({3});
    shift[0] = static_cast<float>(xs[j] - xs[i]);
    pairs.pts3d_j.push_back(cam_pts[j] + shift);
    pairs.conf_i.push_back(torch::full({shapes[i].first, shapes[i].second}, 5.0f));
    pairs.conf_j.push_back(torch::full({shapes[j].first, shapes[j].second}, 5.0f));
  }
  GlobalAlignOptions opt;
  opt.niter = 50;
  opt.pnp = RegistrationPnpSolver();
  const Scene scene = GlobalAlign(pairs, opt);
  ASSERT_EQ(scene.depthmaps.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(scene.depthmaps[k].size(0), shapes[k].first);
    EXPECT_EQ(scene.depthmaps[k].size(1), shapes[k].second);
    EXPECT_EQ(scene.pts3d[k].size(0), shapes[k].first);
    EXPECT_NEAR(scene.focals[k].item<double>() / f, 1.0, 0.02) << k;
  }
  EXPECT_LT(scene.loss_curve.front(), 1e-3);
  EXPECT_LT(scene.final_loss, 1e-2);

  // Known cameras on portrait beside landscape (cameras.json of test3r's own run): each pair is
  // registered with the camera that sees view j's pixels, so the sizes never clash.
  at::Tensor poses = torch::eye(4).repeat({3, 1, 1});
  for (int k = 0; k < 3; ++k) poses[k][0][3] = xs[k];
  opt.known_poses = poses;
  opt.known_focals = torch::full({3}, f);
  opt.init = "known_poses";
  const Scene known = GlobalAlign(pairs, opt);
  EXPECT_LT(align::testing::MaxAbsDiff(known.poses_c2w, poses), 1e-4);
  EXPECT_LT(known.final_loss, 1e-2);
}

namespace {

// The compact store (float16 points, bfloat16 confidences, float16 weights) against the float32
// path on a synthetic scene of 6 views: the same cameras up to a small fraction of what the
// alignment itself gets wrong against the ground truth.
TEST(CompactStore, SameAlignmentAsFloat32) {
  at::set_num_threads(1);
  const int n = 6;
  const std::vector<Edge> edges = MakePairs(n);
  const SyntheticScene synth = MakeSyntheticScene(n, edges, 48, 64, /*seed=*/3);
  PairPredictions compact = synth.predictions;
  compact.Store(PairStorage::kCompact);
  const int64_t pixels = 2 * static_cast<int64_t>(edges.size()) * 48 * 64;
  EXPECT_EQ(synth.predictions.Bytes(), 16 * pixels);
  EXPECT_EQ(compact.Bytes(), 8 * pixels);
  EXPECT_EQ(compact.pts3d_i[0].scalar_type(), at::kHalf);
  EXPECT_EQ(compact.conf_j[0].scalar_type(), at::kBFloat16);

  GlobalAlignOptions opt;
  opt.pnp = RegistrationPnpSolver();
  const Scene full = GlobalAlign(synth.predictions, opt);
  const Scene small = GlobalAlign(compact, opt);
  const CameraErrors diff = CompareCameras(small.poses_c2w, full.poses_c2w);
  const double extent = Extent(full.poses_c2w.narrow(1, 0, 3).select(2, 3));
  const double focal = MaxRelDiff(small.focals, full.focals);
  const double loss = std::abs(small.final_loss / full.final_loss - 1);
  double depth = 0;
  for (int i = 0; i < n; ++i)
    depth = std::max(depth, MaxRelDiff(small.depthmaps[i], full.depthmaps[i]));
  // Against the ground truth (after a similarity): the alignment's own error.
  const double gt_extent = Extent(synth.cams_to_world.narrow(1, 0, 3).select(2, 3));
  const CameraErrors gt_full = CompareCamerasSim3(full.poses_c2w, synth.cams_to_world);
  const CameraErrors gt_small = CompareCamerasSim3(small.poses_c2w, synth.cams_to_world);
  std::printf(
      "compact vs float32: centre %.2e of extent (tol 2.5e-3), rot %.2e deg (tol 0.05), focal rel "
      "%.2e (tol 2e-3), depth rel %.2e (tol 5e-3), loss rel %.2e (tol 1e-3); vs GT: centre "
      "%.2e / %.2e of extent, rot %.3f / %.3f deg (compact / float32, tol 1.25x + 0.01)\n",
      diff.max_center / extent, diff.max_rot_deg, focal, depth, loss,
      gt_small.max_center / gt_extent, gt_full.max_center / gt_extent, gt_small.max_rot_deg,
      gt_full.max_rot_deg);
  EXPECT_LE(diff.max_center, 2.5e-3 * extent);
  EXPECT_LE(diff.max_rot_deg, 0.05);
  EXPECT_LE(focal, 2e-3);
  EXPECT_LE(depth, 5e-3);
  EXPECT_LE(loss, 1e-3);
  // No worse against the ground truth than the float32 path.
  EXPECT_LE(gt_small.max_rot_deg, 1.25 * gt_full.max_rot_deg + 0.01);
  EXPECT_LE(gt_small.max_center, 1.25 * gt_full.max_center + 0.01 * gt_extent);
}

// With active adaptors (or off the CPU) the loss runs on autograd ops over float32 stacks made
// from the compact store: the same value as the kernel on the store itself.
TEST(CompactStore, AutogradLossMatchesTheKernel) {
  at::set_num_threads(1);
  const std::vector<Edge> edges = MakePairs(4);
  PairPredictions pairs = MakeSyntheticScene(4, edges, 24, 32, /*seed=*/1).predictions;
  pairs.Store(PairStorage::kCompact);
  GlobalAlignOptions opt;
  opt.pnp = RegistrationPnpSolver();
  GlobalAligner kernel(pairs, opt);
  kernel.Init();
  opt.allow_pw_adaptors = true;
  GlobalAligner ops(pairs, opt);
  ops.Init();
  EXPECT_NEAR(ops.Loss().item<double>() / kernel.Loss().item<double>(), 1.0, 1e-5);
}

}  // namespace

}  // namespace test3r::align
