#include "test3r/perf/network_bench.h"

#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/torch.h>

#include <chrono>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <utility>

#include "test3r/model/blocks.h"
#include "test3r/model/flops.h"
#include "test3r/model/prompts.h"
#include "test3r/model/runtime.h"
#include "test3r/ttt/tuner.h"
#include "test3r/util/error.h"
#include "test3r/util/format.h"
#include "test3r/util/fs.h"
#include "test3r/util/memory.h"
#include "test3r/util/progress.h"

namespace test3r::perf {

namespace {

using Clock = std::chrono::steady_clock;

template <typename F>
double BestSeconds(int iters, const c10::Device& device, F&& fn) {
  double best = 1e30;
  for (int i = 0; i < iters; ++i) {
    const auto t0 = Clock::now();
    fn();
    model::SynchronizeDevice(device);
    best = std::min(best, SecondsSince(t0));
  }
  return best;
}

// One Test3R step as Tune runs it by default (checkpointed), on the prompts the timings left.
void RunOneTttStep(model::Dust3r& net, int64_t H, int64_t W) {
  const c10::Device device = model::ModelDevice(net);
  auto opts = torch::TensorOptions().device(device);
  net->set_checkpointing(true);
  ttt::TripletLoss(net, torch::rand({1, 3, H, W}, opts), torch::rand({1, 3, H, W}, opts),
                   torch::rand({1, 3, H, W}, opts))
      .backward();
  net->set_checkpointing(false);
  model::SynchronizeDevice(device);
}

void CheckIters(int iters) {
  if (iters < 1) FailOption("iters", iters, "must be >= 1");
}

}  // namespace

PairStages TimePair(model::Dust3r& net, int64_t H, int64_t W, int iters) {
  CheckIters(iters);
  torch::NoGradGuard no_grad;
  const c10::Device device = model::ModelDevice(net);
  at::Tensor pair = torch::rand({2, 3, H, W}, torch::TensorOptions().device(device)) * 2 - 1;
  model::Encoded both = net->encode(pair);  // warm-up, and the tokens for the later stages
  const model::Encoded e1 = both.Slice(0, 1), e2 = both.Slice(1, 2);
  model::Decoded d = net->decode(e1, e2);
  PairStages s;
  s.encoder = BestSeconds(iters, device, [&] { net->encode(pair); });
  s.decoder = BestSeconds(iters, device, [&] { d = net->decode(e1, e2); });
  s.heads = BestSeconds(iters, device, [&] {
    net->head(1, d.view1, H, W);
    net->head(2, d.view2, H, W);
  });
  model::AttentionStats attention;
  model::SetAttentionStats(&attention);
  net->decode(net->encode(pair).Slice(0, 1), e2);
  model::SetAttentionStats(nullptr);
  s.attention = attention.seconds;
  s.attention_gflop = attention.gflop;
  return s;
}

double MeasureMatmulGflops(const c10::Device& device, at::ScalarType dtype) {
  const int64_t n = 1024;
  auto opts = torch::TensorOptions().device(device).dtype(dtype);
  at::Tensor a = torch::randn({n, n}, opts), b = torch::randn({n, n}, opts);
  // The network's product (model::Matmul): for bf16 without AVX-512, float32 products of the
  // bf16 operands, since LibTorch's own kernel there sums in bf16 at a few GFLOP/s.
  const double warm = BestSeconds(1, device, [&] { model::Matmul(a, b); });
  const double s =
      std::min(warm, BestSeconds(warm > 0.2 ? 1 : 5, device, [&] { model::Matmul(a, b); }));
  return 2.0 * n * n * n / s / 1e9;
}

TttStepTimes TimeTttStep(model::Dust3r& net, int64_t H, int64_t W, int64_t prompt_length,
                         int iters) {
  CheckIters(iters);
  const model::ModelConfig& c = net->config();
  const c10::Device device = model::ModelDevice(net);
  ttt::FreezeWeights(net);
  model::Prompts prompts =
      model::ZeroPrompts(c.enc_depth, c.enc_embed_dim, prompt_length, model::PromptVariant::kDeep);
  prompts.tokens = prompts.tokens.to(device).set_requires_grad(true);
  net->set_prompts(prompts);
  auto opts = torch::TensorOptions().device(device);
  at::Tensor ref = torch::rand({1, 3, H, W}, opts), s1 = torch::rand({1, 3, H, W}, opts),
             s2 = torch::rand({1, 3, H, W}, opts);
  auto timed = [&](auto&& fn) {
    model::SynchronizeDevice(device);
    const auto t0 = Clock::now();
    auto r = fn();
    model::SynchronizeDevice(device);
    return std::make_pair(r, SecondsSince(t0));
  };
  auto backward = [&](const at::Tensor& loss) {
    return timed([&] {
             loss.backward();
             return 0;
           })
        .second;
  };
  auto ours = [&] {
    TttStages s;
    auto [enc, te] = timed([&] { return net->encode(torch::cat({ref, s1, s2})); });
    const model::Encoded eref = enc.Slice(0, 1);
    auto [dec, td] = timed([&] {
      return net->decode(model::Encoded::Cat({eref, eref}), enc.Slice(1, 3));
    });
    auto [loss, th] = timed([&] {
      at::Tensor pts = net->head(1, dec.view1, H, W).pts3d;
      return (pts[0] - pts[1]).abs().mean();
    });
    s.encoder = te, s.decoder = td, s.heads = th, s.backward = backward(loss);
    return s;
  };
  auto official = [&] {
    TttStages s;
    auto [ea, te1] = timed([&] { return net->encode(torch::cat({ref, s1})); });
    auto [eb, te2] = timed([&] { return net->encode(torch::cat({ref, s2})); });
    auto [da, td1] = timed([&] { return net->decode(ea.Slice(0, 1), ea.Slice(1, 2)); });
    auto [db, td2] = timed([&] { return net->decode(eb.Slice(0, 1), eb.Slice(1, 2)); });
    auto [loss, th] = timed([&] {
      at::Tensor x1 = net->head(1, da.view1, H, W).pts3d;
      net->head(2, da.view2, H, W);
      at::Tensor x2 = net->head(1, db.view1, H, W).pts3d;
      net->head(2, db.view2, H, W);
      return (x1 - x2).abs().mean();
    });
    s.encoder = te1 + te2, s.decoder = td1 + td2, s.heads = th, s.backward = backward(loss);
    return s;
  };
  auto best = [&](auto&& fn, bool low_memory) {
    net->set_checkpointing(low_memory);
    ResetPeakResidentMemory();
    TttStages b;
    b.encoder = 1e30;
    for (int i = 0; i < iters; ++i) {
      prompts.tokens.mutable_grad() = at::Tensor();
      const TttStages s = fn();
      if (s.total() < b.total()) b = s;
    }
    b.peak_rss_mb = PeakResidentMemoryMb();
    net->set_checkpointing(false);
    return b;
  };
  net->set_checkpointing(true);
  ours();  // warm-up
  TttStepTimes t;
  t.test3r = best(ours, true);
  t.test3r_fast = best(ours, false);
  t.official = best(official, false);  // as upstream runs it
  return t;
}

std::string FormatPairStages(const PairStages& t, const model::ModelConfig& c, int64_t H, int64_t W,
                             double peak) {
  std::ostringstream out;
  out << std::left << std::setw(22) << "stage" << std::right << std::setw(12) << "time"
      << std::setw(10) << "GFLOP" << std::setw(10) << "GFLOP/s" << std::setw(12) << "of sgemm\n";
  auto row = [&](const std::string& name, double s, double f) {
    out << std::left << std::setw(22) << name << std::right << std::setw(12) << FormatSeconds(s)
        << std::fixed << std::setw(10) << std::setprecision(1) << f / 1e9 << std::setw(10)
        << f / s / 1e9 << std::setw(10) << std::setprecision(0) << 100.0 * f / s / 1e9 / peak
        << " %\n";
  };
  const double f_enc = 2 * model::EncoderFlops(c, H, W);
  const double f_dec = model::DecoderFlops(c, H, W);
  const double f_head = 2 * model::HeadFlops(c, H, W);
  row("encoder (2 images)", t.encoder, f_enc);
  row("decoder (both)", t.decoder, f_dec);
  row("heads (both)", t.heads, f_head);
  row("pair total", t.total(), f_enc + f_dec + f_head);
  if (t.attention > 0) row("  attention (enc+dec)", t.attention, t.attention_gflop * 1e9);
  return out.str();
}

std::string FormatTttStep(const TttStepTimes& t) {
  std::ostringstream out;
  out << std::left << std::setw(26) << "schedule" << std::right;
  for (const char* c : {"encoder", "decoder", "heads", "backward", "step"})
    out << std::setw(11) << c;
  out << std::setw(11) << "steps/s" << std::setw(12) << "peak MB\n";
  auto row = [&](const std::string& name, const TttStages& s) {
    out << std::left << std::setw(26) << name << std::right;
    for (double v : {s.encoder, s.decoder, s.heads, s.backward, s.total()})
      out << std::setw(11) << FormatSeconds(v);
    out << std::setw(11) << std::setprecision(3) << 1.0 / s.total() << std::setw(11) << std::fixed
        << std::setprecision(0) << s.peak_rss_mb << std::defaultfloat << "\n";
  };
  row("test3r (--ttt-memory low)", t.test3r);
  row("test3r (--ttt-memory fast)", t.test3r_fast);
  row("naive (official code)", t.official);
  out << "speed-up over naive: " << std::setprecision(2) << t.official.total() / t.test3r.total()
      << "x (low memory), " << t.official.total() / t.test3r_fast.total() << "x (fast)\n";
  return out.str();
}

NetworkBenchReport RunNetworkBench(model::Dust3r& net, const std::string& dtype,
                                   const NetworkBenchOptions& options) {
  if (!options.trace_path.empty()) CheckOutputFile(options.trace_path, "--trace");
  NetworkBenchReport r;
  r.options = options;
  r.dtype = dtype;
  const c10::Device device = model::ModelDevice(net);
  r.device = device.str();
  r.threads = at::get_num_threads();
  r.cpu = HostCpu();
  r.matmul_gflops_fp32 = MeasureMatmulGflops(device, at::kFloat);
  r.matmul_gflops_bf16 = MeasureMatmulGflops(device, at::kBFloat16);
  // As reconstruct's inference does: without it glibc maps and unmaps every block above its
  // dynamic threshold, and the page faults of each fresh block were timed with the ops.
  TuneMallocForTensorLoops();
  ResetPeakResidentMemory();
  r.pair = TimePair(net, options.height, options.width, options.iters);
  r.pair_peak_rss_mb = PeakResidentMemoryMb();
  if (options.ttt)
    r.ttt = TimeTttStep(net, options.height, options.width, options.prompt_length, options.iters);
  if (!options.trace_path.empty()) {
    WriteFileAtomic(options.trace_path, [&](const std::string& tmp) {
      // Exactly one pair (encoder of both images, decoder, both heads), so that the op table
      // compares with upstream's profile of one model(view1, view2).
      const at::Tensor pair = torch::rand({2, 3, options.height, options.width},
                                          torch::TensorOptions().device(model::ModelDevice(net))) *
                                  2 -
                              1;
      torch::autograd::profiler::RecordProfile profile(tmp);  // written when it goes out of scope
      {
        torch::NoGradGuard no_grad;
        const model::Encoded both = net->encode(pair);
        const model::Decoded d = net->decode(both.Slice(0, 1), both.Slice(1, 2));
        net->head(1, d.view1, options.height, options.width);
        net->head(2, d.view2, options.height, options.width);
      }
      if (options.ttt) RunOneTttStep(net, options.height, options.width);
    });
  }
  return r;
}

nlohmann::json LibTorchJson(const model::LibTorchInfo& t) {
  return {{"version", t.version},
          {"blas", t.blas},
          {"onednn", t.onednn},
          {"cpu_capability", t.capability},
          {"cuda_build", t.cuda}};
}

std::string NetworkBenchJson(const NetworkBenchReport& r, const model::ModelConfig& config) {
  const bool bf16 = r.dtype == "bf16" || r.dtype == "bf16-all";
  const model::Bf16FlopShares shares =
      model::Bf16PairFlopShares(config, r.options.height, r.options.width, r.dtype == "bf16-all");
  nlohmann::json j = {
      {"height", r.options.height},
      {"width", r.options.width},
      {"iters", r.options.iters},
      {"dtype", r.dtype},
      {"device", r.device},
      {"threads", r.threads},
      {"pair_seconds", r.pair.total()},
      {"pair_stages_seconds",
       {{"encoder", r.pair.encoder}, {"decoder", r.pair.decoder}, {"heads", r.pair.heads}}},
      {"pair_peak_rss_mb", r.pair_peak_rss_mb},
      {"attention_seconds", r.pair.attention},
      {"attention_gflop", r.pair.attention_gflop},
      {"pair_gflop", model::PairFlops(config, r.options.height, r.options.width) / 1e9},
      {"bf16_flop_share", bf16 ? shares.bf16 : 0.0},
      {"bf16_attention_flop_share", bf16 ? shares.attention : 0.0},
      {"matmul_gflops_fp32", r.matmul_gflops_fp32},
      {"matmul_gflops_bf16", r.matmul_gflops_bf16},
      {"cpu",
       {{"model", r.cpu.model}, {"flags", r.cpu.Flags()}, {"native_bf16", r.cpu.NativeBf16()}}},
      {"libtorch", LibTorchJson(model::HostLibTorch())}};
  if (r.ttt) {
    j["ttt_step_seconds"] = r.ttt->test3r.total();
    j["naive_ttt_step_seconds"] = r.ttt->official.total();
    j["ttt_prompt_length"] = r.options.prompt_length;
    j["ttt_peak_rss_mb"] = r.ttt->test3r.peak_rss_mb;
    j["ttt_fast_step_seconds"] = r.ttt->test3r_fast.total();
    j["ttt_fast_peak_rss_mb"] = r.ttt->test3r_fast.peak_rss_mb;
    j["naive_ttt_peak_rss_mb"] = r.ttt->official.peak_rss_mb;
  }
  return j.dump(2) + "\n";
}

std::string FormatNetworkBench(const NetworkBenchReport& r, const model::ModelConfig& config) {
  const NetworkBenchOptions& o = r.options;
  std::ostringstream s;
  s << "model: " << config.Summary() << "\n"
    << "cpu: " << r.cpu.model << " (" << r.cpu.Flags() << "), device " << r.device << ", threads "
    << r.threads << "\n"
    << model::DescribeLibTorch() << "\n"
    << std::fixed << std::setprecision(1) << "matmul 1024^3: fp32 " << r.matmul_gflops_fp32
    << " GFLOP/s, bf16 " << r.matmul_gflops_bf16 << " GFLOP/s"
    << (r.cpu.avx512f ? "" : " (bf16 operands, float32 products: no AVX-512)") << "\n"
    << "pair " << o.width << "x" << o.height << ", dtype " << r.dtype << ", best of " << o.iters
    << ", peak memory " << std::setprecision(0) << r.pair_peak_rss_mb << " MB\n"
    << std::defaultfloat
    << FormatPairStages(r.pair, config, o.height, o.width,
                        r.dtype == "fp32" ? r.matmul_gflops_fp32 : r.matmul_gflops_bf16);
  if (r.dtype == "bf16" || r.dtype == "bf16-all") {
    const bool heads = r.dtype == "bf16-all";
    const model::Bf16FlopShares shares =
        model::Bf16PairFlopShares(config, o.height, o.width, heads);
    s << std::fixed << std::setprecision(1) << "bf16 operands, float32 sums: " << 100 * shares.bf16
      << " % of the pair's GFLOP (attention " << 100 * shares.attention
      << " %, in the fused kernel's float32 microkernels); float32: the embeddings"
      << (heads ? "" : " and heads") << ", " << 100 * shares.float32() << " %\n"
      << std::defaultfloat;
  }
  if (r.ttt) {
    s << "\nTest3R step (deep prompts, Np = " << o.prompt_length << ")\n" << FormatTttStep(*r.ttt);
  }
  return s.str();
}

}  // namespace test3r::perf
