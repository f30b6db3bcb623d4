// test3r bench: the network stages of one pair (GFLOP/s against the machine's matrix rate), or one
// Test3R step against the official code's schedule.

#include <iomanip>
#include <iostream>
#include <memory>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/perf/network_bench.h"

namespace test3r::cli {
namespace {

struct BenchArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  int size = 0;
  int iters = 3;
  bool ttt = false;
  int64_t prompt_length = 32;
};

void RunBench(const BenchArgs& a) {
  model::Dust3r net = MakeModel(a.source, a.runtime);
  const model::ModelConfig& c = net->config();
  const model::InputSize input = c.Input(a.size);
  const int64_t W = input.size, H = input.LandscapeHeight();
  if (a.ttt) {
    std::cout << "Test3R step (deep prompts, Np = " << a.prompt_length << "), " << W << "x" << H
              << ", best of " << a.iters << "\n"
              << perf::FormatTttStep(perf::TimeTttStep(net, H, W, a.prompt_length, a.iters));
    return;
  }
  const perf::PairStages t = perf::TimePair(net, H, W, a.iters);
  const c10::Device device = model::ModelDevice(net);
  const double peak = perf::MeasureMatmulGflops(device, model::ResolveDtype(a.runtime));
  std::cout << "model: " << c.Summary() << "\n"
            << "pair " << W << "x" << H << ", device " << device << ", dtype " << a.runtime.dtype
            << ", threads " << at::get_num_threads() << ", best of " << a.iters << "\n"
            << "sgemm 1024^3: " << std::fixed << std::setprecision(1) << peak << " GFLOP/s\n"
            << perf::FormatPairStages(t, c, H, W, peak);
}

}  // namespace

void RegisterBench(CLI::App& app) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* cmd = app.add_subcommand(
      "bench", "time the network stages for one pair (GFLOP/s vs the machine's sgemm)");
  AddModelFlags(*cmd, &args->source);
  AddRuntimeFlags(*cmd, &args->runtime);
  AddSizeFlag(*cmd, &args->size);
  cmd->add_option("--iters", args->iters, "repetitions per stage (best is reported)")
      ->capture_default_str();
  cmd->add_flag("--ttt", args->ttt,
                "time one Test3R step (forward + backward) against the naive schedule");
  cmd->add_option("--prompt-length", args->prompt_length, "prompt tokens per layer for --ttt")
      ->capture_default_str();
  MapOption(*cmd, "iters", "--iters");
  cmd->callback([args] { RunBench(*args); });
}

}  // namespace test3r::cli
