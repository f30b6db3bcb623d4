#include "test3r/eval/metrics.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <limits>
#include <string>

#include "test3r/io/safetensors.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace test3r::eval {
namespace {

std::vector<float> Floats(const at::Tensor& t) {
  at::Tensor c = t.to(torch::kFloat32).contiguous().reshape({-1});
  return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
}

std::vector<Point3> Points(const at::Tensor& t) {
  const std::vector<float> f = Floats(t);
  std::vector<Point3> out(f.size() / 3);
  for (size_t i = 0; i < out.size(); ++i) out[i] = {f[3 * i], f[3 * i + 1], f[3 * i + 2]};
  return out;
}

double Scalar(const io::TensorFile& f, const std::string& name) {
  return f.at(name).to(torch::kFloat64).reshape({-1})[0].item<double>();
}

Pose PoseOf(const at::Tensor& t) {
  const std::vector<float> f = Floats(t);
  Pose p;
  std::copy(f.begin(), f.end(), p.begin());
  return p;
}

double MaxAbsDiff(const std::vector<Point3>& a, const std::vector<Point3>& b) {
  EXPECT_EQ(a.size(), b.size());
  double m = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    for (int c = 0; c < 3; ++c) m = std::max(m, std::abs(a[i][c] - b[i][c]));
  }
  return m;
}

void ExpectRel(double actual, double expected, const std::string& what, double tol = 1e-4) {
  EXPECT_LE(std::abs(actual - expected), tol * std::abs(expected))
      << what << ": " << actual << " vs " << expected;
}

class MetricsFixture : public ::testing::Test {
 protected:
  void SetUp() override {
    TEST3R_REQUIRE_FIXTURES();
    file_ = io::LoadSafetensors(testing::FixturesDir() + "/metrics/metrics.safetensors");
  }

  // Steps 5-7 of the fixture (ICP, normals, metrics) from `prefix`.input_pred_pts against
  // input.gt_pts, compared with `prefix`.out.*.
  void CheckMetrics(const std::string& pred_name, const std::string& out) {
    ReconstructionDetail detail;
    const ReconstructionMetrics m =
        EvaluateReconstruction(Points(file_.at(pred_name)), Points(file_.at("input.gt_pts")),
                               ReconstructionOptions(), &detail);
    const std::pair<const char*, double> values[] = {{"acc", m.acc},
                                                     {"acc_med", m.acc_med},
                                                     {"comp", m.comp},
                                                     {"comp_med", m.comp_med},
                                                     {"nc1", m.nc1},
                                                     {"nc1_med", m.nc1_med},
                                                     {"nc2", m.nc2},
                                                     {"nc2_med", m.nc2_med},
                                                     {"icp_fitness", m.icp_fitness},
                                                     {"icp_inlier_rmse", m.icp_inlier_rmse}};
    for (const auto& [name, value] : values) {
      const double expected = Scalar(file_, out + "." + name);
      ExpectRel(value, expected, out + "." + name);
      std::printf("%s.%s: %.9g vs %.9g (rel %.2e)\n", out.c_str(), name, value, expected,
                  std::abs(value - expected) / std::abs(expected));
    }
    const Pose t = PoseOf(file_.at(out + ".icp_transformation"));
    for (int i = 0; i < 16; ++i) EXPECT_NEAR(m.icp_transform[i], t[i], 1e-5) << i;
    EXPECT_LT(MaxAbsDiff(detail.pred_after_icp, Points(file_.at(out + ".pred_pts_after_icp"))),
              1e-5);
    for (const auto& [mine, theirs] : {std::pair{&detail.pred_normals, out + ".pred_normals"},
                                       std::pair{&detail.gt_normals, out + ".gt_normals"}}) {
      const std::vector<Point3> ref = Points(file_.at(theirs));
      ASSERT_EQ(mine->size(), ref.size());
      double worst = 1;
      for (size_t i = 0; i < ref.size(); ++i) {
        const Point3& a = (*mine)[i];
        worst = std::min(worst, std::abs(a[0] * ref[i][0] + a[1] * ref[i][1] + a[2] * ref[i][2]));
      }
      EXPECT_GT(worst, 1 - 1e-6) << theirs;  // same normals up to their arbitrary sign
    }
  }

  io::TensorFile file_;
};

TEST_F(MetricsFixture, NormalisationMatchesUpstream) {
  const at::Tensor pred = file_.at("raw.pred_cam1"), gt = file_.at("raw.gt_cam1");
  const std::vector<uint8_t> valid(pred.numel() / 3, 1);
  const NormalizedClouds c =
      NormalizeScaleShift(Floats(pred), Floats(gt), valid, PoseOf(file_.at("raw.gt_first_pose")));
  for (const char* name : {"gt_shift_z", "pred_shift_z", "gt_scale", "pred_scale"}) {
    const double mine = std::string(name) == "gt_shift_z"     ? c.gt_shift_z
                        : std::string(name) == "pred_shift_z" ? c.pred_shift_z
                        : std::string(name) == "gt_scale"     ? c.gt_scale
                                                              : c.pred_scale;
    ExpectRel(mine, Scalar(file_, std::string("norm.") + name), name, 1e-6);
  }
  EXPECT_LT(MaxAbsDiff(c.pred, Points(file_.at("input.pred_pts"))), 1e-5);
  EXPECT_LT(MaxAbsDiff(c.gt, Points(file_.at("input.gt_pts"))), 1e-5);
}

TEST_F(MetricsFixture, IcpNormalsAndMetricsMatchUpstream) { CheckMetrics("input.pred_pts", "out"); }

TEST_F(MetricsFixture, PerturbedIcpMatchesUpstream) {
  CheckMetrics("perturbed.input_pred_pts", "perturbed.out");
}

TEST(Metrics, MediansAndPoses) {
  EXPECT_EQ(Median({3, 1, 2}), 2);
  EXPECT_EQ(Median({4, 1, 3, 2}), 2.5);
  EXPECT_EQ(LowerMedian({4, 1, 3, 2}), 2);
  EXPECT_TRUE(std::isnan(Median({})));
  const double c = std::cos(0.3), s = std::sin(0.3);
  const Pose p = {c, -s, 0, 1, s, c, 0, 2, 0, 0, 1, 3, 0, 0, 0, 1};
  const Point3 x = Transform(InversePose(p), Transform(p, {0.5, -1, 2}));
  EXPECT_NEAR(x[0], 0.5, 1e-12);
  EXPECT_NEAR(x[1], -1, 1e-12);
  EXPECT_NEAR(x[2], 2, 1e-12);
}

TEST(Metrics, NormalisationByHand) {
  // Three valid pixels and one invalid (ignored) one; GT z {1, 2, 4} -> lower median 2, pred is
  // the GT at half scale with another shift.
  const std::vector<float> gt = {0, 0, 1, 1, 0, 2, 0, 1, 4, 99, 99, 99};
  const std::vector<float> pred = {0, 0, 5.5f, 0.5f, 0, 6, 0, 0.5f, 7, -9, -9, -9};
  const std::vector<uint8_t> valid = {1, 1, 1, 0};
  const NormalizedClouds c = NormalizeScaleShift(pred, gt, valid, IdentityPose());
  EXPECT_EQ(c.gt_shift_z, 2);
  EXPECT_EQ(c.pred_shift_z, 6);
  EXPECT_DOUBLE_EQ(c.gt_scale, 2 * c.pred_scale);
  ASSERT_EQ(c.pred.size(), 3u);
  EXPECT_LT(MaxAbsDiff(c.pred, c.gt), 1e-12);
  EXPECT_THROW(NormalizeScaleShift(pred, gt, {0, 0, 0, 0}, IdentityPose()), Error);
}

TEST(Metrics, IdenticalCloudsArePerfect) {
  // Irregular samples of a gentle wave (on a regular grid the normals' neighbourhoods are ties
  // that the ICP's last-bit changes could break differently).
  std::vector<Point3> cloud;
  uint64_t state = 1;
  auto uniform = [&state] {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<double>(state >> 11) * 0x1.0p-53;
  };
  for (int i = 0; i < 900; ++i) {
    const double x = 1.5 * uniform(), y = 1.5 * uniform();
    cloud.push_back({x, y, 0.05 * std::sin(2 * x + y)});
  }
  const ReconstructionMetrics m = EvaluateReconstruction(cloud, cloud);
  EXPECT_NEAR(m.acc, 0, 1e-9);
  EXPECT_NEAR(m.comp_med, 0, 1e-9);
  EXPECT_NEAR(m.nc, 1, 1e-6);
  EXPECT_NEAR(m.icp_fitness, 1, 1e-12);
  EXPECT_THROW(EvaluateReconstruction({}, cloud), Error);
  std::vector<Point3> bad = cloud;
  bad[3][1] = std::nan("");
  EXPECT_THROW(EvaluateReconstruction(bad, cloud), Error);
}

TEST(Metrics, AccuracyAndCompletionByHand) {
  // GT: a flat 10x10 grid at z = 0, spacing 1; pred: its first 5 rows lifted by 0.1. No ICP, so
  // pred -> GT is 0.1 everywhere; GT -> pred is 0.1 on the first 5 rows, and 1.0..5.0 (to row 4)
  // on the others... measured from (x, y, 0) to (x, 4, 0.1): sqrt((y-4)^2 + 0.01).
  std::vector<Point3> gt, pred;
  for (int y = 0; y < 10; ++y) {
    for (int x = 0; x < 10; ++x) {
      gt.push_back({double(x), double(y), 0});
      if (y < 5) pred.push_back({double(x), double(y), 0.1});
    }
  }
  ReconstructionOptions o;
  o.icp = false;
  const ReconstructionMetrics m = EvaluateReconstruction(pred, gt, o);
  EXPECT_NEAR(m.acc, 0.1, 1e-12);
  EXPECT_NEAR(m.acc_med, 0.1, 1e-12);
  double sum = 0;
  std::vector<double> d;
  for (int y = 0; y < 10; ++y) {
    const double v = y < 5 ? 0.1 : std::sqrt((y - 4) * (y - 4) + 0.01);
    for (int x = 0; x < 10; ++x) d.push_back(v);
    sum += 10 * v;
  }
  EXPECT_NEAR(m.comp, sum / 100, 1e-12);
  EXPECT_NEAR(m.comp_med, 0.5 * (0.1 + std::sqrt(1.01)), 1e-12);  // rows 4 and 5 meet at 50/50
  EXPECT_NEAR(m.nc1, 1, 1e-9);                                    // both planar: normals along z
  EXPECT_NEAR(m.nc, 1, 1e-9);
}

TEST(DepthMetrics, HandComputedValues) {
  // gt 1, 2, 4, 8 (and an invalid 0); pred 2, 4.1, 7.9, 15.2 -> medians (2 + 4) / 2 = 3 and
  // (4.1 + 7.9) / 2 = 6, ratio 0.5: aligned 1, 2.05, 3.95, 7.6 -> rel 0, 0.025, 0.0125, 0.05 ->
  // absrel 2.1875 %; inliers (max ratio < 1.03): 1, 1.025, 1.0127 yes, 1.0526 no -> 75 %.
  const std::vector<float> gt = {1, 2, 4, 8, 0};
  const std::vector<float> pred = {2, 4.1f, 7.9f, 15.2f, 3};
  const DepthMetrics m = EvaluateDepth(pred, gt);
  EXPECT_NEAR(m.scale, 0.5, 1e-7);
  EXPECT_NEAR(m.absrel, 2.1875, 1e-4);
  EXPECT_DOUBLE_EQ(m.inlier_ratio, 75);
  EXPECT_EQ(m.pixels, 4u);

  // Without alignment, clipped to [0.1, 100]: pred 0.01 -> 0.1 (rel 0.9), 150 -> 100 (rel 0).
  DepthOptions raw;
  raw.median_alignment = false;
  const DepthMetrics r = EvaluateDepth({0.01f, 150}, {1, 100}, {}, raw);
  EXPECT_NEAR(r.absrel, 45, 1e-4);
  EXPECT_DOUBLE_EQ(r.inlier_ratio, 50);
  EXPECT_EQ(r.scale, 1);

  // A mask leaves pixels out of both the alignment and the metrics.
  const DepthMetrics masked = EvaluateDepth({1, 2, 100}, {1, 2, 3}, {1, 1, 0});
  EXPECT_NEAR(masked.absrel, 0, 1e-9);
  EXPECT_EQ(masked.pixels, 2u);

  const DepthMetrics none = EvaluateDepth({1}, {0});
  EXPECT_TRUE(std::isnan(none.absrel) && std::isnan(none.inlier_ratio));
  EXPECT_THROW(EvaluateDepth({1, 2}, {1}), Error);
}

TEST(ViewDepthMetrics, AScaledCopyOfTheGroundTruthIsPerfectAndInvalidPixelsAreIgnored) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<float> gt = {1, 2, 4, 8, 0, nan, -1};
  const std::vector<float> pred = {2.5f, 5, 10, 20, 1000, 3, 7};  // the last three are not scored
  const ViewDepthMetrics m = EvaluateViewDepth(pred, gt);
  EXPECT_NEAR(m.abs_rel, 0, 1e-7);
  EXPECT_DOUBLE_EQ(m.delta_1_25, 1);
  EXPECT_DOUBLE_EQ(m.tau_1_03, 1);
  EXPECT_EQ(m.pixels, 4u);
}

TEST(ViewDepthMetrics, HandComputedValues) {
  // Medians (2 + 4) / 2 = 3 and (4.1 + 7.9) / 2 = 6: aligned 1, 2.05, 3.95, 9.2 -> rel 0, 0.025,
  // 0.0125, 0.15 -> 0.046875; max ratios 1, 1.025, 1.0127, 1.15: all < 1.25, three < 1.03.
  ViewDepthMetrics m = EvaluateViewDepth({2, 4.1f, 7.9f, 18.4f, 3}, {1, 2, 4, 8, 0});
  EXPECT_NEAR(m.abs_rel, 0.046875, 1e-6);
  EXPECT_DOUBLE_EQ(m.delta_1_25, 1);
  EXPECT_DOUBLE_EQ(m.tau_1_03, 0.75);
  // Equal medians (scale 1), one pixel twice too far: rel 1 there, an outlier for both.
  m = EvaluateViewDepth({1, 2, 4, 16}, {1, 2, 4, 8});
  EXPECT_NEAR(m.abs_rel, 0.25, 1e-7);
  EXPECT_DOUBLE_EQ(m.delta_1_25, 0.75);
  EXPECT_DOUBLE_EQ(m.tau_1_03, 0.75);
  // No clipping (unlike Table 2's [0.1, 100]): a tiny aligned depth counts its full error.
  m = EvaluateViewDepth({0.001f, 1, 1}, {1, 1, 1});
  EXPECT_NEAR(m.abs_rel, 0.999 / 3, 1e-6);
}

TEST(ViewDepthMetrics, AConstantPredictionScoresTheGroundTruthMedian) {
  // Whatever the constant, it is scaled to the median 2.4: rel 0.2, 0.0909, 0, 0.25, 0.52 ->
  // 0.2121818; max ratios 1.2, 1.0909, 1, 1.333, 2.083 -> delta 3/5, tau 1/5.
  const std::vector<float> gt = {2, 2.2f, 2.4f, 3.2f, 5};
  for (float c : {0.5f, 2.4f, 70.0f}) {
    const ViewDepthMetrics m = EvaluateViewDepth(std::vector<float>(gt.size(), c), gt);
    EXPECT_NEAR(m.abs_rel, (0.2 + 0.2 / 2.2 + 0 + 0.25 + 0.52) / 5, 1e-6) << c;
    EXPECT_DOUBLE_EQ(m.delta_1_25, 0.6) << c;
    EXPECT_DOUBLE_EQ(m.tau_1_03, 0.2) << c;
  }
}

TEST(ViewDepthMetrics, NoValidPixelIsNaNAndTheMeanSkipsIt) {
  const ViewDepthMetrics none = EvaluateViewDepth({1, 2}, {0, 0});
  EXPECT_TRUE(std::isnan(none.abs_rel) && std::isnan(none.delta_1_25) && std::isnan(none.tau_1_03));
  EXPECT_EQ(none.pixels, 0u);
  EXPECT_THROW(EvaluateViewDepth({1, 2}, {1}), Error);

  ViewDepthMetrics a, b;
  a.abs_rel = 0.1, a.delta_1_25 = 0.9, a.tau_1_03 = 0.5, a.pixels = 10;
  b.abs_rel = 0.3, b.delta_1_25 = 0.7, b.tau_1_03 = 0.1, b.pixels = 20;
  const ViewDepthMetrics mean = MeanViewDepth({a, none, b});
  EXPECT_NEAR(mean.abs_rel, 0.2, 1e-12);
  EXPECT_NEAR(mean.delta_1_25, 0.8, 1e-12);
  EXPECT_NEAR(mean.tau_1_03, 0.3, 1e-12);
  EXPECT_EQ(mean.pixels, 30u);
  EXPECT_TRUE(std::isnan(MeanViewDepth({none}).abs_rel));
  EXPECT_EQ(std::string(ViewDepthMetrics::kNames[0]), "depth_abs_rel");
}

}  // namespace
}  // namespace test3r::eval
