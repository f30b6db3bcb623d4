#include "test3r/recon/reconstruct.h"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <utility>

#include "test3r/align/clean_pointcloud.h"
#include "test3r/align/scene_graph.h"
#include "test3r/model/runtime.h"
#include "test3r/pose/pnp.h"
#include "test3r/pose/reconstruct.h"
#include "test3r/recon/sky.h"
#include "test3r/util/error.h"

namespace test3r::recon {

namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

}  // namespace

std::vector<image::Image> LoadImages(const std::vector<std::string>& paths, int size,
                                     bool square_ok, int patch_size) {
  if (paths.empty()) Fail("no images to load");
  std::vector<image::Image> images;
  images.reserve(paths.size());
  for (const auto& p : paths) images.push_back(image::LoadImage(p, size, square_ok, patch_size));
  return images;
}

align::Scene AlignPredictions(const align::PairPredictions& predictions,
                              const std::vector<image::Image>& images,
                              const ReconstructOptions& options,
                              const align::ProgressCallback& progress, bool* used_pair_viewer) {
  align::GlobalAlignOptions ga = options.align;
  if (!ga.pnp) ga.pnp = pose::OpenCvPnpSolver();
  if (options.focal < 0) Fail("known focal ", options.focal, " must be positive");
  if (options.focal > 0 && !ga.known_focals.defined()) {
    int n = 0;
    for (const auto& [i, j] : predictions.edges) n = std::max({n, i + 1, j + 1});
    ga.known_focals = torch::full({n}, options.focal, torch::kFloat64);
  }
  const bool known = ga.known_poses.defined() || ga.known_focals.defined();
  align::Scene scene;
  bool viewer = false;
  const auto& e = predictions.edges;
  const bool two = e.size() == 2 && e[0].first == e[1].second && e[0].second == e[1].first &&
                   std::min(e[0].first, e[0].second) == 0 && std::max(e[0].first, e[0].second) == 1;
  if (options.pair_viewer_for_two && !known && two) {
    scene = pose::ReconstructScene(predictions, ga, progress);  // its pair viewer
    viewer = true;
  } else {
    scene = align::GlobalAlign(predictions, ga, progress);
  }
  if (used_pair_viewer) *used_pair_viewer = viewer;
  if (options.clean_depth) align::CleanPointcloud(scene, ga.min_conf_thr);
  if (options.mask_sky) {
    for (size_t i = 0; i < scene.conf.size() && i < images.size(); ++i) {
      if (!images[i].rgb.defined()) continue;
      const at::Tensor sky = SegmentSky(images[i].rgb).to(scene.conf[i].device());
      if (sky.sizes() != scene.conf[i].sizes())
        Fail("mask_sky: image ", i, " is ", images[i].rgb.sizes(), " but its scene view is ",
             scene.conf[i].sizes());
      scene.conf[i] = scene.conf[i].masked_fill(sky, 0.0);
      scene.masks[i] = scene.conf[i] > ga.min_conf_thr;
    }
  }
  return scene;
}

std::function<void(model::Dust3r&, const std::vector<image::Image>&)> TestTimeTrainingHook(
    const ttt::TuneOptions& options, ttt::TuneResult* result, const ttt::TuneProgress& progress) {
  return [options, result, progress](model::Dust3r& net, const std::vector<image::Image>& images) {
    const auto device = model::ModelDevice(net);
    std::vector<at::Tensor> tensors;
    for (const auto& im : images) tensors.push_back(im.tensor.to(device));
    ttt::TuneResult r = ttt::Tune(net, tensors, options, progress);
    if (result) *result = std::move(r);
  };
}

ReconstructResult ReconstructImages(model::Dust3r& net, std::vector<image::Image> images,
                                    const ReconstructOptions& options,
                                    const ReconstructHooks& hooks) {
  if (images.empty()) Fail("no images to reconstruct");
  ReconstructResult r;
  if (images.size() == 1) images.push_back(images[0]);  // upstream duplicates a lone image
  r.images = std::move(images);

  auto start = Clock::now();
  if (hooks.before_inference) hooks.before_inference(net, r.images);
  r.seconds.ttt = Since(start);

  start = Clock::now();
  r.pairs = align::MakePairs(static_cast<int>(r.images.size()), options.scene_graph, true);
  if (r.pairs.empty()) Fail("scene graph ", options.scene_graph, " gives no pairs");
  std::vector<at::Tensor> tensors;
  for (const auto& im : r.images) tensors.push_back(im.tensor);
  r.predictions =
      InferPairs(net, tensors, r.pairs, options.inference, &r.inference, hooks.inference_progress);
  r.seconds.inference = Since(start);
  if (hooks.after_inference) hooks.after_inference(r);

  start = Clock::now();
  r.scene = AlignPredictions(r.predictions, r.images, options, hooks.alignment_progress,
                             &r.used_pair_viewer);
  r.seconds.alignment = Since(start);
  return r;
}

ReconstructResult Reconstruct(model::Dust3r& net, const std::vector<std::string>& paths,
                              const ReconstructOptions& options, const ReconstructHooks& hooks) {
  const auto start = Clock::now();
  std::vector<image::Image> images =
      LoadImages(paths, options.size, options.square_ok, net->config().patch_size);
  const double load = Since(start);
  ReconstructResult r = ReconstructImages(net, std::move(images), options, hooks);
  r.seconds.load = load;
  return r;
}

}  // namespace test3r::recon
