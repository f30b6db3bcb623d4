// test3r bench: the network stages of one pair (GFLOP/s against the machine's matrix rate), or one
// Test3R step against the official code's schedule.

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
  bool json = false;
  std::string trace;
};

void RunBench(const BenchArgs& a) {
  model::Dust3r net = MakeModel(a.source, a.runtime);
  if (!a.json) std::cout << "runtime: " << model::DescribeRuntime(a.runtime) << "\n";
  const model::InputSize input = net->config().Input(a.size);
  const perf::NetworkBenchReport r = perf::RunNetworkBench(
      net, model::DtypeName(a.runtime),
      {input.LandscapeHeight(), input.size, a.iters, a.ttt, a.prompt_length, a.trace});
  std::cout << (a.json ? perf::NetworkBenchJson(r, net->config())
                       : perf::FormatNetworkBench(r, net->config()));
}

}  // namespace

void RegisterBench(CLI::App& app) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* cmd = app.add_subcommand(
      "bench", "time the network stages for one pair (GFLOP/s vs the machine's sgemm)");
  AddModelFlags(*cmd, &args->source, &args->runtime);
  AddOptions(
      *cmd,
      {model::SizeOption(&args->size),
       OptionSpec{"iters", &args->iters, "repetitions per stage (best is reported)"}.Range(1, 1000),
       {"ttt", &args->ttt, "time one Test3R step (forward + backward) against the naive schedule"},
       OptionSpec{"prompt-length", &args->prompt_length, "prompt tokens per layer for --ttt"}.Range(
           1, model::kMaxPromptLength),
       {"json", &args->json, "print one JSON object (the timings, rates, memory, CPU)"},
       {"trace", &args->trace, "write a Chrome trace of one more pair (and step) to this file"}});
  cmd->callback([args] { RunBench(*args); });
}

}  // namespace test3r::cli
