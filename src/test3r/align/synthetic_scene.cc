#include "test3r/align/synthetic_scene.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>

#include "test3r/util/error.h"

namespace test3r::align {

namespace {

at::Tensor RotY(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  return torch::tensor({c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c}, torch::kFloat64).reshape({3, 3});
}

}  // namespace

SyntheticScene MakeSyntheticScene(int n, const std::vector<align::Edge>& edges, int height,
                                  int width, uint64_t seed, double noise, PairStorage storage) {
  if (n < 2 || height < 2 || width < 2)
    Fail("synthetic scene: bad size ", n, " x ", height, "x", width);
  torch::NoGradGuard no_grad;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  const auto f64 = torch::TensorOptions().dtype(torch::kFloat64);
  SyntheticScene scene;
  scene.focal = 0.8 * width;
  const double cx = width / 2.0, cy = height / 2.0;
  const at::Tensor v = torch::arange(height, f64).view({height, 1}).expand({height, width});
  const at::Tensor u = torch::arange(width, f64).view({1, width}).expand({height, width});
  const at::Tensor rays = torch::stack(
      {(u - cx) / scene.focal, (v - cy) / scene.focal, torch::ones({height, width}, f64)},
      -1);  // [H, W, 3] camera frame, z = 1

  scene.cams_to_world = torch::zeros({n, 4, 4}, torch::kFloat32);
  std::vector<at::Tensor> world(n), rotation(n), centre(n);
  // Cameras on an arc of radius 4 around (0, 0, 4), each looking at that point.
  const double step = std::min(10.0, 40.0 / (n - 1)) * M_PI / 180;
  for (int i = 0; i < n; ++i) {
    const double theta = step * (i - (n - 1) / 2.0);
    centre[i] = torch::tensor(
        {4 * std::sin(theta), 0.05 * std::sin(1.0 * i), 4 - 4 * std::cos(theta)}, f64);
    rotation[i] = RotY(-theta);
    const at::Tensor d = torch::matmul(rays, rotation[i].t());  // world directions
    // Ray / surface intersection by fixed-point iteration on the ray parameter (= z-depth); the
    // bump slopes keep it a contraction.
    at::Tensor t = torch::full({height, width}, 4.0, f64);
    for (int it = 0; it < 40; ++it) {
      const at::Tensor p = centre[i] + d * t.unsqueeze(-1);
      const at::Tensor z =
          4.0 + 0.2 * torch::sin(1.5 * p.select(-1, 0)) * torch::cos(1.5 * p.select(-1, 1));
      t = (z - centre[i][2]) / d.select(-1, 2);
    }
    world[i] = centre[i] + d * t.unsqueeze(-1);
    scene.depthmaps.push_back(t.to(torch::kFloat32));
    at::Tensor pose = torch::eye(4, f64);
    pose.narrow(0, 0, 3).narrow(1, 0, 3).copy_(rotation[i]);
    pose.narrow(0, 0, 3).select(1, 3).copy_(centre[i]);
    scene.cams_to_world[i].copy_(pose);
  }
  const double sigma = noise * 4.0;
  for (const auto& [i, j] : edges) {
    if (i < 0 || j < 0 || i >= n || j >= n) Fail("synthetic scene: bad edge (", i, ", ", j, ")");
    const double s = 0.5 + 1.5 * torch::rand({1}, gen, f64).item<double>();
    auto in_cam_i = [&](const at::Tensor& w) {
      return torch::matmul(w - centre[i], rotation[i]);  // R^T (w - c), row vectors
    };
    auto noisy = [&](const at::Tensor& p) {
      return (s * (p + sigma * torch::randn(p.sizes(), gen, f64))).to(torch::kFloat32);
    };
    auto conf = [&] {
      return (1 + torch::randn({height, width}, gen, f64).exp()).to(torch::kFloat32);
    };
    const bool compact = storage == PairStorage::kCompact;
    auto points = [&](const at::Tensor& p) { return compact ? CompactPoints(p) : p; };
    auto confidence = [&](const at::Tensor& c) { return compact ? CompactConfidence(c) : c; };
    scene.predictions.edges.emplace_back(i, j);
    scene.predictions.pts3d_i.push_back(points(noisy(in_cam_i(world[i]))));
    scene.predictions.conf_i.push_back(confidence(conf()));
    scene.predictions.pts3d_j.push_back(points(noisy(in_cam_i(world[j]))));
    scene.predictions.conf_j.push_back(confidence(conf()));
  }
  return scene;
}

}  // namespace test3r::align
