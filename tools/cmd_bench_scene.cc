// test3r bench-scene: (1) pairwise inference over the complete graph of n = 2..8 images with the
// encoder cache against upstream's per-pair encoding; (2) global-alignment iterations per second
// on synthetic predictions (n = 4 and 8 complete, 16 swin-4).

#include <torch/torch.h>

#include <chrono>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>

#include "commands.h"
#include "common.h"
#include "test3r/align/global_aligner.h"
#include "test3r/align/scene_graph.h"
#include "test3r/pose/pnp.h"
#include "test3r/recon/inference.h"
#include "test3r/recon/synthetic.h"
#include "test3r/util/error.h"

namespace test3r::cli {

namespace {

struct BenchSceneArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  int size = 512;
  int min_images = 2, max_images = 8;
  int batch_size = 8;
  int ga_iters = 20;
  std::vector<std::string> ga_configs = {"4:complete", "8:complete", "16:swin-4"};
  bool skip_inference = false, skip_ga = false;
};

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Peak resident memory since the last reset (VmHWM; writing 5 to clear_refs resets it).
void ResetPeakMemory() { std::ofstream("/proc/self/clear_refs") << "5"; }
double PeakMemoryMbSinceReset() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  }
  return 0;
}

void BenchInference(const BenchSceneArgs& a) {
  model::Dust3r net = MakeModel(a.source);
  model::PlaceModel(net, a.runtime);
  const c10::Device device = model::ResolveDevice(a.runtime);
  // 512 -> 512x384 (landscape, as upstream's 4:3 crop), 224 -> 224x224.
  const int64_t w = a.size, h = a.size == 224 ? 224 : a.size * 3 / 4;
  torch::NoGradGuard no_grad;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(0);
  std::vector<at::Tensor> images;
  for (int i = 0; i < a.max_images; ++i)
    images.push_back((torch::rand({1, 3, h, w}, gen) * 2 - 1).to(device));
  recon::InferenceOptions opt;
  opt.batch_size = a.batch_size;
  {  // warm-up
    std::vector<at::Tensor> two(images.begin(), images.begin() + 2);
    recon::InferPairs(net, two, align::MakePairs(2), opt);
  }
  std::cout
      << "inference, complete graph, " << w << "x" << h << ", batch " << a.batch_size << ", "
      << a.runtime.dtype << " on " << a.runtime.device << "\n"
      << "   n  pairs  enc(cache)  enc(naive)   cache s (enc +    dec)    naive s   naive/cache"
         "   max|diff|\n";
  for (int n = a.min_images; n <= a.max_images; ++n) {
    std::vector<at::Tensor> sub(images.begin(), images.begin() + n);
    const std::vector<align::Edge> edges = align::MakePairs(n, "complete");
    recon::InferenceStats cached, naive;
    auto t0 = Clock::now();
    const align::PairPredictions pc = recon::InferPairs(net, sub, edges, opt, &cached);
    const double tc = Since(t0);
    t0 = Clock::now();
    const align::PairPredictions pn = recon::InferPairsNaive(net, sub, edges, opt, &naive);
    const double tn = Since(t0);
    double diff = 0;
    for (size_t e = 0; e < edges.size(); ++e)
      diff = std::max(diff, (pc.pts3d_j[e] - pn.pts3d_j[e]).abs().max().item<double>());
    if (cached.images_encoded != n)
      Fail("encoder cache: ", cached.images_encoded, " images encoded for n = ", n);
    std::cout << std::setw(4) << n << std::setw(7) << edges.size() << std::setw(12)
              << cached.images_encoded << std::setw(12) << naive.images_encoded << std::fixed
              << std::setprecision(3) << std::setw(10) << tc << " (" << std::setprecision(2)
              << std::setw(5) << cached.encoder_seconds << " + " << std::setw(6)
              << cached.decoder_seconds << ")" << std::setprecision(3) << std::setw(10) << tn
              << std::setprecision(2) << std::setw(14) << tn / tc << std::scientific
              << std::setprecision(1) << std::setw(12) << diff << std::defaultfloat << "\n";
  }
}

void BenchAlignment(const BenchSceneArgs& a) {
  const c10::Device device = model::ResolveDevice(a.runtime);
  const int w = 512, h = 384;
  std::cout << "global alignment, " << w << "x" << h << ", synthetic predictions, " << a.ga_iters
            << " iterations after the MST init, on " << a.runtime.device << "\n"
            << "   n  graph          edges   init s   it/s    peak MB\n";
  for (const std::string& spec : a.ga_configs) {
    const size_t colon = spec.find(':');
    if (colon == std::string::npos) Fail("--ga ", spec, ": expected N:GRAPH, e.g. 8:complete");
    const int n = std::stoi(spec.substr(0, colon));
    const std::string graph = spec.substr(colon + 1);
    const std::vector<align::Edge> edges = align::MakePairs(n, graph);
    recon::SyntheticScene synth = recon::MakeSyntheticScene(n, edges, h, w);
    align::PairPredictions& p = synth.predictions;
    for (auto* list : {&p.pts3d_i, &p.conf_i, &p.pts3d_j, &p.conf_j})
      for (auto& t : *list) t = t.to(device);
    ResetPeakMemory();
    align::GlobalAlignOptions opt;
    opt.niter = a.ga_iters;
    opt.pnp = pose::OpenCvPnpSolver();
    auto t0 = Clock::now();
    align::GlobalAligner ga(p, opt);
    ga.Init();
    if (device.is_cuda()) torch::cuda::synchronize();
    const double init = Since(t0);
    t0 = Clock::now();
    ga.Optimize();  // opt.niter = ga_iters steps
    if (device.is_cuda()) torch::cuda::synchronize();
    const double steps = Since(t0);
    std::cout << std::setw(4) << n << "  " << std::left << std::setw(14) << graph << std::right
              << std::setw(6) << edges.size() << std::fixed << std::setprecision(2) << std::setw(9)
              << init << std::setw(7) << a.ga_iters / steps << std::setprecision(0) << std::setw(11)
              << PeakMemoryMbSinceReset() << std::defaultfloat << "\n";
  }
}

void RunBenchScene(const BenchSceneArgs& a) {
  if (a.size != 512 && a.size != 224) Fail("--size ", a.size, ": expected 512 or 224");
  if (a.min_images < 2 || a.max_images < a.min_images)
    Fail("--min-images/--max-images: need 2 <= min <= max");
  if (a.ga_iters < 1) Fail("--ga-iters ", a.ga_iters, ": must be >= 1");
  model::ApplyThreads(a.runtime);
  model::ResolveDtype(a.runtime);
  std::cout << "threads: " << at::get_num_threads() << "\n";
  if (!a.skip_inference) BenchInference(a);
  if (!a.skip_ga) BenchAlignment(a);
}

}  // namespace

void RegisterBenchScene(CLI::App& app) {
  auto args = std::make_shared<BenchSceneArgs>();
  CLI::App* cmd = app.add_subcommand(
      "bench-scene",
      "encoder cache vs per-pair encoding for n = 2..8 images; global-alignment iterations/s");
  AddModelFlags(*cmd, &args->source);
  AddRuntimeFlags(*cmd, &args->runtime);
  cmd->add_option("--size", args->size, "512 (512x384) or 224")->capture_default_str();
  cmd->add_option("--min-images", args->min_images, "smallest n")->capture_default_str();
  cmd->add_option("--max-images", args->max_images, "largest n")->capture_default_str();
  cmd->add_option("--batch-size", args->batch_size, "pairs per decoder batch")
      ->capture_default_str();
  cmd->add_option("--ga-iters", args->ga_iters, "timed alignment iterations per configuration")
      ->capture_default_str();
  cmd->add_option("--ga", args->ga_configs, "alignment configurations N:GRAPH")
      ->capture_default_str();
  cmd->add_flag("--skip-inference", args->skip_inference, "alignment only (no network needed)");
  cmd->add_flag("--skip-ga", args->skip_ga, "inference only");
  cmd->callback([args] { RunBenchScene(*args); });
}

}  // namespace test3r::cli
