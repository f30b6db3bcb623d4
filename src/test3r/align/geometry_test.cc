#include "test3r/align/geometry.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

namespace test3r::align {
namespace {

at::Tensor RandomRotations(int64_t n, uint64_t seed) {
  torch::manual_seed(seed);
  at::Tensor q = torch::randn({n, 4}, torch::kFloat64);
  return QuatToRotmat(q / q.norm(2, -1, true));
}

TEST(Geometry, SignedExpm1InvertsSignedLog1p) {
  const at::Tensor x = torch::linspace(-5, 5, 101, torch::kFloat64);
  EXPECT_LT((SignedExpm1(SignedLog1p(x)) - x).abs().max().item<double>(), 1e-12);
  EXPECT_EQ(SignedExpm1(torch::zeros({1})).item<float>(), 0.f);
  EXPECT_NEAR(SignedExpm1(torch::full({1}, -1.0, torch::kFloat64)).item<double>(), -(M_E - 1),
              1e-12);
}

TEST(Geometry, QuaternionConventionIsXyzw) {
  // 90 degrees about z: q = (0, 0, sin 45, cos 45).
  const double s = std::sqrt(0.5);
  const at::Tensor r = QuatToRotmat(torch::tensor({0.0, 0.0, s, s}, torch::kFloat64));
  const at::Tensor expected =
      torch::tensor({0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0}, torch::kFloat64).view({3, 3});
  EXPECT_LT((r - expected).abs().max().item<double>(), 1e-12);
}

TEST(Geometry, RotmatToQuatRoundTripsEveryBranch) {
  at::Tensor rots = RandomRotations(200, 1);
  // Near-identity and near-180-degree rotations exercise the trace and diagonal branches.
  rots = torch::cat({rots, torch::eye(3, torch::kFloat64).unsqueeze(0),
                     torch::diag(torch::tensor({1.0, -1.0, -1.0}, torch::kFloat64)).unsqueeze(0),
                     torch::diag(torch::tensor({-1.0, 1.0, -1.0}, torch::kFloat64)).unsqueeze(0),
                     torch::diag(torch::tensor({-1.0, -1.0, 1.0}, torch::kFloat64)).unsqueeze(0)});
  const at::Tensor q = RotmatToQuat(rots);
  EXPECT_LT((q.norm(2, -1) - 1).abs().max().item<double>(), 1e-12);
  EXPECT_LT((QuatToRotmat(q) - rots).abs().max().item<double>(), 1e-12);
  // scipy picks w = +(1 + trace)/... for the trace branch: identity -> (0, 0, 0, 1).
  EXPECT_NEAR(q[200][3].item<double>(), 1.0, 1e-15);
}

TEST(Geometry, RawToPosesNormalisesTheQuaternion) {
  const at::Tensor raw = torch::tensor({0.0, 0.0, 2.0, 2.0, 0.5, -0.5, 0.0}).view({1, 7});
  const at::Tensor pose = RawToPoses(raw)[0];
  EXPECT_NEAR(pose[0][1].item<float>(), -1.f, 1e-6);
  EXPECT_NEAR(pose[0][3].item<float>(), std::expm1(0.5), 1e-6);
  EXPECT_NEAR(pose[1][3].item<float>(), -std::expm1(0.5), 1e-6);
  EXPECT_EQ(pose[3][3].item<float>(), 1.f);
  const at::Tensor back =
      PoseToRaw(pose.narrow(0, 0, 3).narrow(1, 0, 3), pose.narrow(0, 0, 3).select(1, 3));
  EXPECT_LT((RawToPoses(back.unsqueeze(0))[0] - pose).abs().max().item<float>(), 1e-6);
}

TEST(Geometry, WeightedRegistrationRecoversASimilarity) {
  torch::manual_seed(3);
  const at::Tensor x = torch::randn({500, 3}, torch::kFloat64);
  const at::Tensor r = RandomRotations(1, 5)[0];
  const at::Tensor t = torch::tensor({0.3, -1.0, 2.0}, torch::kFloat64);
  const double s = 1.7;
  at::Tensor y = s * x.mm(r.t()) + t;
  // Outliers with zero weight must not matter.
  y.narrow(0, 0, 50).add_(10.0);
  at::Tensor w = torch::rand({500}, torch::kFloat64) + 0.5;
  w.narrow(0, 0, 50).zero_();
  const Similarity sim = RigidPointsRegistration(x, y, w);
  EXPECT_NEAR(sim.scale, s, 1e-10);
  EXPECT_LT((sim.rotation - r).abs().max().item<double>(), 1e-10);
  EXPECT_LT((sim.translation - t).abs().max().item<double>(), 1e-10);
  // A reflection in the data still yields a proper rotation.
  const at::Tensor mirrored = x * torch::tensor({1.0, 1.0, -1.0}, torch::kFloat64);
  const Similarity refl = RigidPointsRegistration(x, mirrored);
  EXPECT_NEAR(torch::det(refl.rotation).item<double>(), 1.0, 1e-10);
  const at::Tensor m = sim.Matrix();
  EXPECT_NEAR(m[0][0].item<float>(), s * r[0][0].item<double>(), 1e-5);
}

TEST(Geometry, GeotrfBatchedAndSingle) {
  const at::Tensor pose = torch::eye(4).unsqueeze(0).repeat({2, 1, 1});
  pose[1][0][3] = 1.0;
  const at::Tensor pts = torch::ones({2, 4, 5, 3});
  const at::Tensor out = Geotrf(pose, pts);
  EXPECT_EQ(out.sizes(), pts.sizes());
  EXPECT_FLOAT_EQ(out[1][2][3][0].item<float>(), 2.f);
  EXPECT_FLOAT_EQ(out[0][2][3][0].item<float>(), 1.f);
  EXPECT_FLOAT_EQ(Geotrf(pose[1], pts)[0][0][0][0].item<float>(), 2.f);
}

TEST(Geometry, XyGridAndBackProjection) {
  const at::Tensor grid = XyGrid(4, 3, torch::TensorOptions().dtype(torch::kFloat32));
  EXPECT_EQ(grid.sizes(), (std::vector<int64_t>{3, 4, 2}));
  EXPECT_EQ(grid[2][1][0].item<float>(), 1.f);  // x = column
  EXPECT_EQ(grid[2][1][1].item<float>(), 2.f);  // y = row
  const at::Tensor depth = torch::full({3, 4}, 2.f);
  const at::Tensor pts = DepthmapToPts3d(depth, 10, 2, 1.5);
  EXPECT_FLOAT_EQ(pts[0][0][0].item<float>(), -0.4f);
  EXPECT_FLOAT_EQ(pts[0][0][1].item<float>(), -0.3f);
  EXPECT_FLOAT_EQ(pts[0][0][2].item<float>(), 2.f);
}

TEST(Geometry, WeiszfeldRecoversThePinholeFocal) {
  const int64_t h = 48, w = 64;
  const double f = 57.5;
  torch::manual_seed(11);
  const at::Tensor depth = torch::rand({h, w}) * 3 + 1;
  const at::Tensor pts = DepthmapToPts3d(depth, f, w / 2.0, h / 2.0);
  EXPECT_NEAR(EstimateFocal(pts), f, 1e-3);
  const at::Tensor noisy = pts + 0.001 * torch::randn(pts.sizes());
  EXPECT_NEAR(EstimateFocal(noisy) / f, 1.0, 5e-3);
  const at::Tensor batch =
      EstimateFocalWeiszfeld(torch::stack({pts, pts * 2}), torch::tensor({w / 2.0, h / 2.0}));
  EXPECT_EQ(batch.size(0), 2);
  EXPECT_NEAR(batch[1].item<double>(), f, 1e-3);
}

TEST(Geometry, RotationAngle) {
  const double a = 0.01;  // radians about x
  const at::Tensor r =
      torch::tensor({1.0, 0.0, 0.0, 0.0, std::cos(a), -std::sin(a), 0.0, std::sin(a), std::cos(a)},
                    torch::kFloat64)
          .view({3, 3});
  EXPECT_NEAR(RotationAngleDeg(r, torch::eye(3, torch::kFloat64)), a * 180 / M_PI, 1e-9);
}

}  // namespace
}  // namespace test3r::align
