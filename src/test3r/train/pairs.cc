#include "test3r/train/pairs.h"

#include <torch/torch.h>

#include "test3r/util/error.h"

namespace test3r::train {

TrainView PairSampler::MakeView(const eval::EvalScene& scene, size_t view) {
  TrainView out;
  out.image = scene.images.at(view)
                  .tensor.reshape({3, scene.images[view].height, scene.images[view].width})
                  .to(torch::kFloat32);
  const cv::Mat& depth = scene.depths.at(view);
  if (depth.rows != out.image.size(1) || depth.cols != out.image.size(2)) {
    Fail(scene.sources.at(view), ": depth ", depth.cols, "x", depth.rows, " does not match image ",
         out.image.size(2), "x", out.image.size(1));
  }
  std::vector<float> points;
  std::vector<uint8_t> valid;
  eval::DepthToWorld(depth, scene.intrinsics.at(view), scene.poses.at(view), &points, &valid);
  out.points =
      torch::from_blob(points.data(), {depth.rows, depth.cols, 3}, torch::kFloat32).clone();
  out.valid = torch::from_blob(valid.data(), {depth.rows, depth.cols}, torch::kUInt8)
                  .to(torch::kBool)
                  .clone();
  at::Tensor c2w = torch::empty({4, 4}, torch::kFloat64);
  for (int i = 0; i < 16; ++i) c2w.view({-1})[i] = scene.poses[view][i];
  out.world_to_cam = torch::linalg_inv(c2w).to(torch::kFloat32);
  return out;
}

PairSampler::PairSampler(eval::DatasetKind kind, const eval::DatasetOptions& options) {
  auto dataset = eval::Dataset::Open(kind, options);
  for (size_t s = 0; s < dataset->scenes().size(); ++s) {
    const eval::EvalScene scene = dataset->Load(s);
    if (scene.images.size() < 2) Fail(options.root, "/", scene.name, ": fewer than two views");
    std::vector<TrainView> views;
    for (size_t v = 0; v < scene.images.size(); ++v) views.push_back(MakeView(scene, v));
    for (const auto& v : views) {
      if (v.image.sizes() != views[0].image.sizes()) {
        Fail(options.root, "/", scene.name, ": views of different sizes");
      }
    }
    scenes_.push_back(std::move(views));
  }
  if (scenes_.empty()) Fail(options.root, ": no scenes");
  for (const auto& s : scenes_) {
    if (s[0].image.sizes() != scenes_[0][0].image.sizes()) {
      Fail(options.root, ": scenes of different image sizes (training batches need one size)");
    }
  }
}

PairSampler::PairSampler(std::vector<std::vector<TrainView>> scenes) : scenes_(std::move(scenes)) {
  if (scenes_.empty()) Fail("PairSampler: no scenes");
  for (const auto& s : scenes_) {
    if (s.size() < 2) Fail("PairSampler: a scene with fewer than two views");
  }
}

size_t PairSampler::num_views() const {
  size_t n = 0;
  for (const auto& s : scenes_) n += s.size();
  return n;
}
int64_t PairSampler::height() const { return scenes_[0][0].image.size(1); }
int64_t PairSampler::width() const { return scenes_[0][0].image.size(2); }

PairBatch PairSampler::Sample(int batch, std::mt19937_64& rng) const {
  std::vector<at::Tensor> im1, im2, p1, p2, v1, v2;
  for (int b = 0; b < batch; ++b) {
    const auto& scene = scenes_[std::uniform_int_distribution<size_t>(0, scenes_.size() - 1)(rng)];
    const size_t i = std::uniform_int_distribution<size_t>(0, scene.size() - 1)(rng);
    size_t j = std::uniform_int_distribution<size_t>(0, scene.size() - 2)(rng);
    if (j >= i) ++j;
    const TrainView& a = scene[i];
    const TrainView& c = scene[j];
    // World points into camera 1: R p + t.
    const at::Tensor rot = a.world_to_cam.slice(0, 0, 3).slice(1, 0, 3);
    const at::Tensor trans = a.world_to_cam.slice(0, 0, 3).select(1, 3);
    im1.push_back(a.image);
    im2.push_back(c.image);
    p1.push_back(torch::matmul(a.points, rot.t()) + trans);
    p2.push_back(torch::matmul(c.points, rot.t()) + trans);
    v1.push_back(a.valid);
    v2.push_back(c.valid);
  }
  return {torch::stack(im1), torch::stack(im2), torch::stack(p1),
          torch::stack(p2),  torch::stack(v1),  torch::stack(v2)};
}

}  // namespace test3r::train
