#include "test3r/perf/scene_bench.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "test3r/align/geometry.h"
#include "test3r/align/global_aligner.h"
#include "test3r/align/scene_graph.h"
#include "test3r/align/synthetic_scene.h"
#include "test3r/image/image.h"
#include "test3r/model/runtime.h"
#include "test3r/perf/network_bench.h"
#include "test3r/pose/pnp.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/synth/synth.h"
#include "test3r/ttt/triplets.h"
#include "test3r/util/cpu.h"
#include "test3r/util/error.h"
#include "test3r/util/memory.h"
#include "test3r/util/progress.h"

namespace test3r::perf {

namespace {

using Clock = std::chrono::steady_clock;
double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t k = v.size() / 2;
  return v.size() % 2 ? v[k] : (v[k - 1] + v[k]) / 2;
}

constexpr double kMb = 1024.0 * 1024.0;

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
    row.cached_seconds = SecondsSince(t0);
    t0 = Clock::now();
    const align::PairPredictions pn = recon::InferPairsNaive(net, sub, edges, opt, &row.naive);
    row.naive_seconds = SecondsSince(t0);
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
                           const c10::Device& device, align::PairStorage storage) {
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
  row.resolved = align::ResolveSceneGraph(row.graph, row.images);
  std::optional<align::ImageSimilarity> similarity;
  if (align::NeedsSimilarity(row.resolved)) {
    // The cameras' closeness stands in for the encoder descriptors' similarity.
    const at::Tensor c2w = align::MakeSyntheticScene(row.images, {}, 2, 2).cams_to_world;
    const at::Tensor centres = c2w.narrow(1, 0, 3).select(2, 3).to(torch::kFloat64);
    similarity = align::ImageSimilarity{row.images, {}};
    for (int i = 0; i < row.images; ++i)
      for (int j = 0; j < row.images; ++j)
        similarity->values.push_back(
            static_cast<float>(-(centres[i] - centres[j]).norm().item<double>()));
  }
  const std::vector<align::Edge> edges =
      align::MakePairs(row.images, row.resolved, true, "", similarity ? &*similarity : nullptr);
  row.edges = static_cast<int>(edges.size());
  row.start_memory_mb = CurrentResidentMemoryMb();
  align::SyntheticScene synth =
      align::MakeSyntheticScene(row.images, edges, h, w, 0, 0.005, storage);
  align::PairPredictions& p = synth.predictions;
  for (auto* list : {&p.pts3d_i, &p.conf_i, &p.pts3d_j, &p.conf_j})
    for (auto& t : *list) t = t.to(device);
  row.store_mb = static_cast<double>(p.Bytes()) / kMb;
  ResetPeakResidentMemory();
  align::GlobalAlignOptions opt;
  opt.niter = iters;
  opt.pnp = pose::OpenCvPnpSolver();
  auto t0 = Clock::now();
  align::GlobalAligner ga(p, opt);
  ga.Init();
  model::SynchronizeDevice(device);
  row.init_seconds = SecondsSince(t0);
  t0 = Clock::now();
  ga.Optimize();  // opt.niter steps
  model::SynchronizeDevice(device);
  row.iterations_per_second = iters / SecondsSince(t0);
  row.peak_memory_mb = PeakResidentMemoryMb();
  return row;
}

PoseErrors ComparePoses(const at::Tensor& estimated, const at::Tensor& truth) {
  const at::Tensor est = estimated.detach().to(torch::kCPU, torch::kFloat64);
  const at::Tensor gt = truth.detach().to(torch::kCPU, torch::kFloat64);
  const int64_t n = est.size(0);
  if (n < 2 || gt.size(0) != n) Fail("pose errors: ", n, " estimated poses for ", gt.size(0));
  PoseErrors out;
  auto rot = [](const at::Tensor& p, int64_t i) { return p[i].narrow(0, 0, 3).narrow(1, 0, 3); };
  std::vector<double> relative;
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t j = i + 1; j < n; ++j) {
      const at::Tensor r_est = rot(est, i).t().mm(rot(est, j));
      const at::Tensor r_gt = rot(gt, i).t().mm(rot(gt, j));
      relative.push_back(align::RotationAngleDeg(r_est, r_gt));
    }
  }
  out.median_relative_rotation_deg = Median(relative);
  out.max_relative_rotation_deg = *std::max_element(relative.begin(), relative.end());
  // Centres: the similarity that best takes the estimated centres onto the true ones (Umeyama).
  const at::Tensor c_est = est.narrow(1, 0, 3).select(2, 3).contiguous();
  const at::Tensor c_gt = gt.narrow(1, 0, 3).select(2, 3).contiguous();
  const double extent = (std::get<0>(c_gt.max(0)) - std::get<0>(c_gt.min(0))).norm().item<double>();
  const align::Similarity sim =
      align::RigidPointsRegistration(c_est, c_gt, at::Tensor(), /*compute_scaling=*/true);
  const at::Tensor moved = c_est.mm(sim.rotation.to(torch::kFloat64).t()) * sim.scale +
                           sim.translation.to(torch::kFloat64);
  // Rotations: the one global rotation G that best takes the estimated onto the true ones
  // (chordal: G = special Procrustes of sum R_gt R_est^T), then each view's angle.
  at::Tensor m = torch::zeros({3, 3}, torch::kFloat64);
  for (int64_t i = 0; i < n; ++i) m += rot(gt, i).mm(rot(est, i).t());
  const auto [u, sv, v] = torch::svd(m);
  at::Tensor d = torch::eye(3, torch::kFloat64);
  d[2][2] = torch::det(u.mm(v.t())).item<double>() < 0 ? -1.0 : 1.0;
  const at::Tensor r = u.mm(d).mm(v.t());
  for (int64_t i = 0; i < n; ++i) {
    out.frame_centre_error.push_back((moved[i] - c_gt[i]).norm().item<double>() /
                                     std::max(extent, 1e-12));
    out.frame_rotation_deg.push_back(align::RotationAngleDeg(r.mm(rot(est, i)), rot(gt, i)));
  }
  out.median_centre_error = Median(out.frame_centre_error);
  out.max_centre_error =
      *std::max_element(out.frame_centre_error.begin(), out.frame_centre_error.end());
  return out;
}

CurveRow TimeReconstruction(model::Dust3r& net, int n, const SceneBenchOptions& o) {
  CurveRow row;
  row.images = n;
  row.ttt = o.curve_ttt;
  const model::InputSize input = net->config().Input(o.size);
  synth::SynthOptions so;
  so.views = n;
  so.width = static_cast<int>(input.size);
  so.height = static_cast<int>(input.LandscapeHeight());
  const std::vector<synth::View> views = synth::RenderScene(so, 0);
  // Reconstruct's path from decoded pixels (the PNG files `synth` writes hold the same ones).
  recon::SceneInput scene;
  at::Tensor gt = torch::zeros({n, 4, 4}, torch::kFloat64);
  const image::Resize resize = recon::NetworkInput(net->config(), o.size);
  for (int k = 0; k < n; ++k) {
    scene.images.push_back(image::PreprocessRgb(views[k].rgb, resize));
    for (int c = 0; c < 16; ++c) gt[k][c / 4][c % 4] = views[k].camera.cam_to_world[c];
  }
  recon::ReconstructOptions ro;
  ro.size = o.size;
  ro.scene_graph = o.curve_graph;
  ro.pair_storage = o.pair_storage;
  ro.inference.batch_size = o.batch_size;
  ro.align.niter = o.curve_niter;
  if (o.curve_ttt) ro.ttt = ttt::TuneOptions{};
  ResetPeakResidentMemory();
  const recon::ReconstructResult r = recon::Reconstruct(&net, std::move(scene), ro);
  row.peak_memory_mb = PeakResidentMemoryMb();
  row.graph = r.scene_graph;
  row.pairs = static_cast<int>(r.pairs.size());
  if (r.tuning) {
    row.triplets = r.tuning->num_triplets;
  } else {  // what Test3R would tune on, as Reconstruct draws them
    ttt::TripletOptions t = ttt::TuneOptions{}.triplets;
    if (r.scene_graph != "complete") t.neighbours = align::Neighbours(n, r.pairs);
    row.triplets = static_cast<int>(ttt::MakeTriplets(n, t).size());
  }
  row.inference_seconds = r.seconds.inference;
  row.ttt_seconds = r.seconds.ttt;
  row.alignment_seconds = r.seconds.alignment;
  row.store_mb = static_cast<double>(r.predictions.Bytes()) / kMb;
  row.errors = ComparePoses(r.scene.poses_c2w, gt);
  return row;
}

std::string FormatCurveHeader() {
  return "   n  graph                          pairs  triplets   infer s   ttt s  align s  "
         "peak MB  store MB  rel rot med/max deg  centre err med/max\n";
}

std::string FormatCurveRow(const CurveRow& r) {
  std::ostringstream out;
  out << std::setw(4) << r.images << "  " << std::left << std::setw(29) << r.graph << std::right
      << std::setw(7) << r.pairs << std::setw(10) << r.triplets << std::fixed
      << std::setprecision(1) << std::setw(10) << r.inference_seconds << std::setw(8)
      << (r.ttt ? r.ttt_seconds : 0.0) << std::setw(9) << r.alignment_seconds
      << std::setprecision(0) << std::setw(9) << r.peak_memory_mb << std::setprecision(1)
      << std::setw(10) << r.store_mb << std::setprecision(2) << std::setw(12)
      << r.errors.median_relative_rotation_deg << " / " << std::setw(6)
      << r.errors.max_relative_rotation_deg << std::setprecision(4) << std::setw(10)
      << r.errors.median_centre_error << " / " << std::setw(6) << r.errors.max_centre_error
      << std::defaultfloat << (r.ttt ? "  (Test3R)" : "") << "\n";
  return out.str();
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
  out << "   n  graph                          edges   init s   it/s    peak MB   start MB  "
         "store MB\n";
  for (const AlignmentRow& r : rows) {
    const std::string graph = r.graph == r.resolved ? r.graph : r.graph + " = " + r.resolved;
    out << std::setw(4) << r.images << "  " << std::left << std::setw(29) << graph << std::right
        << std::setw(6) << r.edges << std::fixed << std::setprecision(2) << std::setw(9)
        << r.init_seconds << std::setw(7) << r.iterations_per_second << std::setprecision(0)
        << std::setw(11) << r.peak_memory_mb << std::setw(11) << r.start_memory_mb << std::setw(10)
        << r.store_mb << std::defaultfloat << "\n";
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
      {"skip-ga", &o->skip_ga, "inference only"},
      {"pair-storage", &o->pair_storage,
       "pair predictions held compact (float16 points, bfloat16 confidences) or float32",
       "pair_storage"},
      {"curve", &o->curve,
       "cost curve: reconstruct synthetic sequences of these numbers of views (e.g. 8 16 32), "
       "timed, with camera errors against the true poses",
       "curve"},
      {"curve-graph", &o->curve_graph, "the curve's scene graph", "curve_graph"},
      {"curve-ttt", &o->curve_ttt, "the curve with Test3R (slow)"},
      OptionSpec{"curve-niter", &o->curve_niter, "the curve's alignment iterations", "curve_niter"}
          .Range(0, 1000000),
      {"curve-csv", &o->curve_csv, "write the curve's per-view errors to this CSV file",
       "curve_csv"}};
}

namespace {

// The curve's numbers of views; errors name the value.
std::vector<int> CurveSizes(const std::vector<std::string>& values) {
  std::vector<int> out;
  for (const std::string& v : values) {
    size_t used = 0;
    int n = 0;
    try {
      n = std::stoi(v, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != v.size() || n < 3 || n > align::kMaxSceneImages)
      FailOption("curve", v, "expected a number of views in [3, ", align::kMaxSceneImages, "]");
    out.push_back(n);
  }
  return out;
}

}  // namespace

void RunSceneBench(const SceneBenchOptions& o, const model::RuntimeOptions& runtime,
                   const std::function<model::Dust3r()>& make_model, std::ostream& s) {
  CheckRangesOf(o, SceneBenchOptionTable);
  if (o.pair_storage != "compact" && o.pair_storage != "float32")
    FailOption("pair_storage", o.pair_storage, "expected compact or float32");
  const align::PairStorage storage = align::ParsePairStorage(o.pair_storage);
  const std::vector<int> curve = CurveSizes(o.curve);
  try {  // a bad graph name fails before any work
    for (int n : curve) {
      const std::string graph = align::ResolveSceneGraph(o.curve_graph, n);
      if (!align::NeedsSimilarity(graph)) (void)align::MakePairs(n, graph);
    }
  } catch (const OptionError&) {
    throw;
  } catch (const Error& e) {
    FailOption("curve_graph", o.curve_graph, e.what());
  }
  model::ApplyThreads(runtime);
  model::ResolveDtype(runtime);
  s << "threads: " << at::get_num_threads() << ", CPU: " << HostCpu().model << " ("
    << HostCpu().Flags() << "), sgemm 1024^3: " << std::fixed << std::setprecision(1)
    << MeasureMatmulGflops(model::ResolveDevice(runtime), torch::kFloat32) << " GFLOP/s"
    << std::defaultfloat << "\n"
    << std::flush;
  std::optional<model::Dust3r> net;
  if (!o.skip_inference) {
    net = make_model();
    const model::InputSize input = (*net)->config().Input(o.size);
    const int64_t w = input.size, h = input.LandscapeHeight();
    s << "inference, complete graph, " << w << "x" << h << ", batch " << o.batch_size << ", "
      << model::DtypeName(runtime) << " on " << runtime.device << "\n"
      << std::flush
      << FormatSceneInference(
             TimeSceneInference(*net, h, w, o.min_images, o.max_images, o.batch_size));
  }
  if (!o.skip_ga) {
    const c10::Device device = model::ResolveDevice(runtime);
    const int w = 512, h = 384;
    s << "global alignment, " << w << "x" << h << ", synthetic predictions (" << o.pair_storage
      << "), " << o.ga_iters << " iterations after the MST init, on " << runtime.device << "\n"
      << std::flush;
    std::vector<AlignmentRow> rows;
    for (const std::string& spec : o.ga_configs) {
      rows.push_back(TimeAlignment(spec, h, w, o.ga_iters, device, storage));
      s << FormatAlignment({rows.back()}) << std::flush;
    }
  }
  if (curve.empty()) return;
  if (!net) net = make_model();
  const model::InputSize input = (*net)->config().Input(o.size);
  s << "cost curve: synthetic sequences at " << input.size << "x" << input.LandscapeHeight()
    << ", graph " << o.curve_graph << ", pairs " << o.pair_storage << ", " << o.curve_niter
    << " alignment iterations" << (o.curve_ttt ? ", Test3R" : "") << "; centre errors in units "
    << "of the true trajectory's extent\n"
    << FormatCurveHeader() << std::flush;
  std::ofstream csv;
  if (!o.curve_csv.empty()) {
    csv.open(o.curve_csv);
    if (!csv) FailOption("curve_csv", o.curve_csv, "cannot be written");
    csv << "views,graph,frame,rotation_deg,centre_error\n";
  }
  for (int n : curve) {
    const CurveRow row = TimeReconstruction(*net, n, o);
    s << FormatCurveRow(row) << std::flush;
    if (csv.is_open()) {
      for (int k = 0; k < n; ++k)
        csv << n << "," << row.graph << "," << k << "," << row.errors.frame_rotation_deg[k] << ","
            << row.errors.frame_centre_error[k] << "\n";
      csv.flush();
    }
  }
}

}  // namespace test3r::perf
