#include <torch/torch.h>

#include <chrono>
#include <iomanip>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "test3r/model/flops.h"
#include "test3r/model/prompts.h"
#include "test3r/util/error.h"

namespace test3r::cli {

namespace {

struct BenchArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  int size = 512;
  int iters = 3;
  bool ttt = false;
  int64_t prompt_length = 32;
};

using Clock = std::chrono::steady_clock;

template <typename F>
double BestSeconds(int iters, const c10::Device& device, F&& fn) {
  double best = 1e30;
  for (int i = 0; i < iters; ++i) {
    const auto t0 = Clock::now();
    fn();
    if (device.is_cuda()) torch::cuda::synchronize();
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count());
  }
  return best;
}

// The machine's float32 matrix-multiply rate, the yardstick for the stages' GFLOP/s.
double MeasureSgemmGflops(const c10::Device& device, at::ScalarType dtype) {
  const int64_t n = 1024;
  auto opts = torch::TensorOptions().device(device).dtype(dtype);
  at::Tensor a = torch::randn({n, n}, opts), b = torch::randn({n, n}, opts);
  torch::mm(a, b);  // warm-up
  const double s = BestSeconds(5, device, [&] { torch::mm(a, b); });
  return 2.0 * n * n * n / s / 1e9;
}

// One Test3R step (two pairs sharing ref, forward + backward to the prompts), our schedule vs the
// official code's (model(ref, src1) and model(ref, src2): ref encoded twice, both heads run).
void RunTttBench(model::Dust3r& net, const BenchArgs& a, int64_t H, int64_t W,
                 const c10::Device& device) {
  const model::ModelConfig& c = net->config();
  for (auto& p : net->parameters(true)) p.set_requires_grad(false);
  model::Prompts prompts = model::ZeroPrompts(c.enc_depth, c.enc_embed_dim, a.prompt_length,
                                              model::PromptVariant::kDeep);
  prompts.tokens = prompts.tokens.to(device).set_requires_grad(true);
  net->set_prompts(prompts);
  auto opts = torch::TensorOptions().device(device);
  at::Tensor ref = torch::rand({1, 3, H, W}, opts), s1 = torch::rand({1, 3, H, W}, opts),
             s2 = torch::rand({1, 3, H, W}, opts);
  auto sync = [&] {
    if (device.is_cuda()) torch::cuda::synchronize();
  };
  struct Split {
    double enc = 0, dec = 0, head = 0, backward = 0;
    double total() const { return enc + dec + head + backward; }
  };
  auto timed = [&](auto&& fn) {
    sync();
    const auto t0 = Clock::now();
    auto r = fn();
    sync();
    return std::make_pair(r, std::chrono::duration<double>(Clock::now() - t0).count());
  };
  auto ours = [&] {
    Split s;
    auto [enc, te] = timed([&] { return net->encode(torch::cat({ref, s1, s2})); });
    model::Encoded eref{enc.tokens.slice(0, 0, 1), enc.positions.slice(0, 0, 1), H, W, {}};
    model::Encoded e1{torch::cat({eref.tokens, eref.tokens}),
                      torch::cat({eref.positions, eref.positions}),
                      H,
                      W,
                      {}};
    model::Encoded e2{enc.tokens.slice(0, 1), enc.positions.slice(0, 1), H, W, {}};
    auto [dec, td] = timed([&] { return net->decode(e1, e2); });
    auto [loss, th] = timed([&] {
      at::Tensor pts = net->head(1, dec.view1, H, W).pts3d;
      return (pts[0] - pts[1]).abs().mean();
    });
    auto [unused, tb] = timed([&] {
      loss.backward();
      return 0;
    });
    (void)unused;
    s.enc = te, s.dec = td, s.head = th, s.backward = tb;
    return s;
  };
  auto naive = [&] {
    Split s;
    auto [ea, te1] = timed([&] { return net->encode(torch::cat({ref, s1})); });
    auto [eb, te2] = timed([&] { return net->encode(torch::cat({ref, s2})); });
    auto half = [&](const model::Encoded& e, int64_t i) {
      return model::Encoded{e.tokens.slice(0, i, i + 1), e.positions.slice(0, i, i + 1), H, W, {}};
    };
    auto [da, td1] = timed([&] { return net->decode(half(ea, 0), half(ea, 1)); });
    auto [db, td2] = timed([&] { return net->decode(half(eb, 0), half(eb, 1)); });
    auto [loss, th] = timed([&] {
      at::Tensor x1 = net->head(1, da.view1, H, W).pts3d;
      net->head(2, da.view2, H, W);
      at::Tensor x2 = net->head(1, db.view1, H, W).pts3d;
      net->head(2, db.view2, H, W);
      return (x1 - x2).abs().mean();
    });
    auto [unused, tb] = timed([&] {
      loss.backward();
      return 0;
    });
    (void)unused;
    s.enc = te1 + te2, s.dec = td1 + td2, s.head = th, s.backward = tb;
    return s;
  };
  auto best = [&](auto&& fn) {
    Split b;
    b.enc = 1e30;
    for (int i = 0; i < a.iters; ++i) {
      prompts.tokens.mutable_grad() = at::Tensor();
      Split s = fn();
      if (s.total() < b.total()) b = s;
    }
    return b;
  };
  ours();  // warm-up
  const Split o = best(ours), n = best(naive);
  std::cout << "Test3R step (deep prompts, Np = " << a.prompt_length << "), " << W << "x" << H
            << ", best of " << a.iters << "\n"
            << std::left << std::setw(26) << "schedule" << std::right << std::setw(11) << "encoder"
            << std::setw(11) << "decoder" << std::setw(11) << "heads" << std::setw(11) << "backward"
            << std::setw(11) << "step" << std::setw(11) << "steps/s\n";
  auto row = [&](const std::string& name, const Split& s) {
    std::cout << std::left << std::setw(26) << name << std::right << std::setw(11)
              << FormatSeconds(s.enc) << std::setw(11) << FormatSeconds(s.dec) << std::setw(11)
              << FormatSeconds(s.head) << std::setw(11) << FormatSeconds(s.backward)
              << std::setw(11) << FormatSeconds(s.total()) << std::setw(10) << std::setprecision(3)
              << 1.0 / s.total() << "\n";
  };
  row("test3r (ref once, head 1)", o);
  row("naive (official code)", n);
  std::cout << "speed-up: " << std::setprecision(2) << n.total() / o.total() << "x\n";
}

void RunBench(const BenchArgs& a) {
  model::ApplyThreads(a.runtime);
  const c10::Device device = model::ResolveDevice(a.runtime);
  const at::ScalarType dtype = model::ResolveDtype(a.runtime);
  model::Dust3r net = MakeModel(a.source);
  model::PlaceModel(net, a.runtime);
  const model::ModelConfig& c = net->config();
  int64_t H = 384, W = 512;
  if (a.size == 224)
    H = W = 224;
  else if (a.size != 512)
    Fail("--size ", a.size, ": expected 512 or 224");

  if (a.ttt) {
    RunTttBench(net, a, H, W, device);
    return;
  }
  torch::NoGradGuard no_grad;
  at::Tensor pair = torch::rand({2, 3, H, W}, torch::TensorOptions().device(device)) * 2 - 1;
  model::Encoded both = net->encode(pair);  // warm-up, and the tokens for the later stages
  model::Encoded e1{both.tokens.slice(0, 0, 1), both.positions.slice(0, 0, 1), H, W, {}};
  model::Encoded e2{both.tokens.slice(0, 1), both.positions.slice(0, 1), H, W, {}};
  model::Decoded d = net->decode(e1, e2);

  const double t_enc = BestSeconds(a.iters, device, [&] { net->encode(pair); });
  const double t_dec = BestSeconds(a.iters, device, [&] { d = net->decode(e1, e2); });
  const double t_head = BestSeconds(a.iters, device, [&] {
    net->head(1, d.view1, H, W);
    net->head(2, d.view2, H, W);
  });
  const double f_enc = 2 * model::EncoderFlops(c, H, W);
  const double f_dec = model::DecoderFlops(c, H, W);
  const double f_head = 2 * model::HeadFlops(c, H, W);
  const double peak = MeasureSgemmGflops(device, dtype);

  std::cout << "model: " << c.Summary() << "\n"
            << "pair " << W << "x" << H << ", device " << device << ", dtype " << a.runtime.dtype
            << ", threads " << torch::get_num_threads() << ", best of " << a.iters << "\n"
            << "sgemm 1024^3: " << std::fixed << std::setprecision(1) << peak << " GFLOP/s\n"
            << std::left << std::setw(22) << "stage" << std::right << std::setw(12) << "time"
            << std::setw(10) << "GFLOP" << std::setw(10) << "GFLOP/s" << std::setw(12)
            << "of sgemm\n";
  auto row = [&](const std::string& name, double t, double f) {
    std::cout << std::left << std::setw(22) << name << std::right << std::setw(12)
              << FormatSeconds(t) << std::setw(10) << std::setprecision(1) << f / 1e9
              << std::setw(10) << f / t / 1e9 << std::setw(10) << std::setprecision(0)
              << 100.0 * f / t / 1e9 / peak << " %\n";
  };
  row("encoder (2 images)", t_enc, f_enc);
  row("decoder (both)", t_dec, f_dec);
  row("heads (both)", t_head, f_head);
  row("pair total", t_enc + t_dec + t_head, f_enc + f_dec + f_head);
}

}  // namespace

void RegisterBench(CLI::App& app) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* cmd = app.add_subcommand(
      "bench", "time the network stages for one pair (GFLOP/s vs the machine's sgemm)");
  AddModelFlags(*cmd, &args->source);
  AddRuntimeFlags(*cmd, &args->runtime);
  cmd->add_option("--size", args->size, "512 (512x384 pair) or 224 (224x224)")
      ->capture_default_str();
  cmd->add_option("--iters", args->iters, "repetitions per stage (best is reported)")
      ->capture_default_str();
  cmd->add_flag("--ttt", args->ttt,
                "time one Test3R step (forward + backward) against the naive schedule");
  cmd->add_option("--prompt-length", args->prompt_length, "prompt tokens per layer for --ttt")
      ->capture_default_str();
  cmd->callback([args] { RunBench(*args); });
}

}  // namespace test3r::cli
