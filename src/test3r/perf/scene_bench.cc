#include "test3r/perf/scene_bench.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <chrono>
#include <iomanip>
#include <sstream>

#include "test3r/align/global_aligner.h"
#include "test3r/align/scene_graph.h"
#include "test3r/align/synthetic_scene.h"
#include "test3r/model/runtime.h"
#include "test3r/pose/pnp.h"
#include "test3r/util/error.h"
#include "test3r/util/memory.h"

namespace test3r::perf {

namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

void Sync(const c10::Device& device) {
  if (device.is_cuda()) torch::cuda::synchronize();
}

}  // namespace

std::vector<SceneInferenceRow> TimeSceneInference(model::Dust3r& net, int64_t h, int64_t w,
                                                  int min_images, int max_images, int batch_size) {
  if (min_images < 2 || max_images < min_images)
    FailOption("images", std::to_string(min_images) + ".." + std::to_string(max_images),
               "need 2 <= min <= max");
  torch::NoGradGuard no_grad;
  const c10::Device device = model::ModelDevice(net);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(0);
  std::vector<at::Tensor> images;
  for (int i = 0; i < max_images; ++i)
    images.push_back((torch::rand({1, 3, h, w}, gen) * 2 - 1).to(device));
  recon::InferenceOptions opt;
  opt.batch_size = batch_size;
  {  // warm-up
    std::vector<at::Tensor> two(images.begin(), images.begin() + 2);
    recon::InferPairs(net, two, align::MakePairs(2), opt);
  }
  std::vector<SceneInferenceRow> rows;
  for (int n = min_images; n <= max_images; ++n) {
    SceneInferenceRow row;
    row.images = n;
    std::vector<at::Tensor> sub(images.begin(), images.begin() + n);
    const std::vector<align::Edge> edges = align::MakePairs(n, "complete");
    row.pairs = static_cast<int>(edges.size());
    auto t0 = Clock::now();
    const align::PairPredictions pc = recon::InferPairs(net, sub, edges, opt, &row.cached);
    row.cached_seconds = Since(t0);
    t0 = Clock::now();
    const align::PairPredictions pn = recon::InferPairsNaive(net, sub, edges, opt, &row.naive);
    row.naive_seconds = Since(t0);
    for (size_t e = 0; e < edges.size(); ++e) {
      row.max_difference =
          std::max(row.max_difference, (pc.pts3d_j[e] - pn.pts3d_j[e]).abs().max().item<double>());
    }
    if (row.cached.images_encoded != n)
      Fail("encoder cache: ", row.cached.images_encoded, " images encoded for n = ", n);
    rows.push_back(row);
  }
  return rows;
}

AlignmentRow TimeAlignment(const std::string& spec, int64_t h, int64_t w, int iters,
                           const c10::Device& device) {
  if (iters < 1) FailOption("ga_iters", iters, "must be >= 1");
  const size_t colon = spec.find(':');
  if (colon == std::string::npos) FailOption("ga", spec, "expected N:GRAPH, e.g. 8:complete");
  AlignmentRow row;
  try {
    row.images = std::stoi(spec.substr(0, colon));
  } catch (const std::exception&) {
    FailOption("ga", spec, "expected N:GRAPH, e.g. 8:complete");
  }
  if (row.images < 2 || row.images > kMaxBenchImages)
    FailOption("ga", spec, "N must be in [2, ", kMaxBenchImages, "]");
  row.graph = spec.substr(colon + 1);
  const std::vector<align::Edge> edges = align::MakePairs(row.images, row.graph);
  row.edges = static_cast<int>(edges.size());
  align::SyntheticScene synth = align::MakeSyntheticScene(row.images, edges, h, w);
  align::PairPredictions& p = synth.predictions;
  for (auto* list : {&p.pts3d_i, &p.conf_i, &p.pts3d_j, &p.conf_j})
    for (auto& t : *list) t = t.to(device);
  ResetPeakResidentMemory();
  align::GlobalAlignOptions opt;
  opt.niter = iters;
  opt.pnp = pose::OpenCvPnpSolver();
  auto t0 = Clock::now();
  align::GlobalAligner ga(p, opt);
  ga.Init();
  Sync(device);
  row.init_seconds = Since(t0);
  t0 = Clock::now();
  ga.Optimize();  // opt.niter steps
  Sync(device);
  row.iterations_per_second = iters / Since(t0);
  row.peak_memory_mb = PeakResidentMemoryMb();
  return row;
}

std::string FormatSceneInference(const std::vector<SceneInferenceRow>& rows) {
  std::ostringstream out;
  out << "   n  pairs  enc(cache)  enc(naive)   cache s (enc +    dec)    naive s   naive/cache"
         "   max|diff|\n";
  for (const SceneInferenceRow& r : rows) {
    out << std::setw(4) << r.images << std::setw(7) << r.pairs << std::setw(12)
        << r.cached.images_encoded << std::setw(12) << r.naive.images_encoded << std::fixed
        << std::setprecision(3) << std::setw(10) << r.cached_seconds << " (" << std::setprecision(2)
        << std::setw(5) << r.cached.encoder_seconds << " + " << std::setw(6)
        << r.cached.decoder_seconds << ")" << std::setprecision(3) << std::setw(10)
        << r.naive_seconds << std::setprecision(2) << std::setw(14)
        << r.naive_seconds / r.cached_seconds << std::scientific << std::setprecision(1)
        << std::setw(12) << r.max_difference << std::defaultfloat << "\n";
  }
  return out.str();
}

std::string FormatAlignment(const std::vector<AlignmentRow>& rows) {
  std::ostringstream out;
  out << "   n  graph          edges   init s   it/s    peak MB\n";
  for (const AlignmentRow& r : rows) {
    out << std::setw(4) << r.images << "  " << std::left << std::setw(14) << r.graph << std::right
        << std::setw(6) << r.edges << std::fixed << std::setprecision(2) << std::setw(9)
        << r.init_seconds << std::setw(7) << r.iterations_per_second << std::setprecision(0)
        << std::setw(11) << r.peak_memory_mb << std::defaultfloat << "\n";
  }
  return out.str();
}

OptionTable SceneBenchOptionTable(SceneBenchOptions* o) {
  return {
      model::SizeOption(&o->size),
      OptionSpec{"min-images", &o->min_images, "smallest n", "images"}.Range(2, kMaxBenchImages),
      OptionSpec{"max-images", &o->max_images, "largest n"}.Range(2, kMaxBenchImages),
      OptionSpec{"batch-size", &o->batch_size, "pairs per decoder batch", "inference.batch_size"}
          .Range(1, 1024),
      OptionSpec{"ga-iters", &o->ga_iters, "timed alignment iterations per configuration",
                 "ga_iters"}
          .Range(1, 100000),
      {"ga", &o->ga_configs, "alignment configurations N:GRAPH"},
      {"skip-inference", &o->skip_inference, "alignment only (no network needed)"},
      {"skip-ga", &o->skip_ga, "inference only"}};
}

void RunSceneBench(const SceneBenchOptions& o, const model::RuntimeOptions& runtime,
                   const std::function<model::Dust3r()>& make_model, std::ostream& s) {
  CheckRangesOf(o, SceneBenchOptionTable);
  model::ApplyThreads(runtime);
  model::ResolveDtype(runtime);
  s << "threads: " << at::get_num_threads() << "\n";
  if (!o.skip_inference) {
    model::Dust3r net = make_model();
    const model::InputSize input = net->config().Input(o.size);
    const int64_t w = input.size, h = input.LandscapeHeight();
    s << "inference, complete graph, " << w << "x" << h << ", batch " << o.batch_size << ", "
      << model::DtypeName(runtime) << " on " << runtime.device << "\n"
      << std::flush
      << FormatSceneInference(
             TimeSceneInference(net, h, w, o.min_images, o.max_images, o.batch_size));
  }
  if (o.skip_ga) return;
  const c10::Device device = model::ResolveDevice(runtime);
  const int w = 512, h = 384;
  s << "global alignment, " << w << "x" << h << ", synthetic predictions, " << o.ga_iters
    << " iterations after the MST init, on " << runtime.device << "\n";
  std::vector<AlignmentRow> rows;
  for (const std::string& spec : o.ga_configs)
    rows.push_back(TimeAlignment(spec, h, w, o.ga_iters, device));
  s << FormatAlignment(rows);
}

}  // namespace test3r::perf
