#include <torch/torch.h>

#include <chrono>
#include <iomanip>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "test3r/model/flops.h"
#include "test3r/util/error.h"

namespace test3r::cli {

namespace {

struct BenchArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  int size = 512;
  int iters = 3;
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
  cmd->callback([args] { RunBench(*args); });
}

}  // namespace test3r::cli
