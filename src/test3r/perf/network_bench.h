#pragma once

// Timings of the network for `test3r bench`: one inference pair stage by stage, the machine's
// matrix-multiply rate as the yardstick, and one Test3R step with test3r's schedule against the
// official code's. Best of `iters` runs each (a warm-up run first).

#include <c10/core/Device.h>
#include <c10/core/ScalarType.h>

#include <cstdint>
#include <optional>
#include <string>

#include "test3r/model/dust3r.h"
#include "test3r/util/cpu.h"

namespace test3r::perf {

struct PairStages {
  double encoder = 0, decoder = 0, heads = 0;  // seconds (encoder: both images, one batch)
  // Within encoder + decoder: the attention products of one more encode + decode.
  double attention = 0, attention_gflop = 0;
  double total() const { return encoder + decoder + heads; }
};

// One pair of random H x W images through encode, decode and both heads, without autograd.
PairStages TimePair(model::Dust3r& net, int64_t height, int64_t width, int iters);

// GFLOP/s of a 1024^3 matrix product in `dtype` on `device`.
double MeasureMatmulGflops(const c10::Device& device, at::ScalarType dtype);

struct TttStages {
  double encoder = 0, decoder = 0, heads = 0, backward = 0;
  double peak_rss_mb = 0;  // of this schedule's runs alone
  double total() const { return encoder + decoder + heads + backward; }
};

struct TttStepTimes {
  // Ref encoded once, both pairs decoded as one batch, head 1 only; activations recomputed in
  // backward (the default, --ttt-memory low).
  TttStages test3r;
  TttStages test3r_fast;  // the same with every activation kept (--ttt-memory fast)
  TttStages official;     // model(ref, src1) and model(ref, src2): ref encoded twice, both heads
};

// One Test3R step (forward + backward to deep prompts of `prompt_length` tokens) on random
// H x W images, in the three schedules, each with its own peak memory (measured in that order,
// so a larger earlier peak does not hide a smaller later one). The network's weights are frozen;
// its prompts are replaced.
TttStepTimes TimeTttStep(model::Dust3r& net, int64_t height, int64_t width, int64_t prompt_length,
                         int iters);

// The tables `test3r bench` prints: stage times, GFLOP and GFLOP/s against `matmul_gflops`; the
// two Test3R schedules with the speed-up.
std::string FormatPairStages(const PairStages& t, const model::ModelConfig& config, int64_t height,
                             int64_t width, double matmul_gflops);
std::string FormatTttStep(const TttStepTimes& t);

// Everything `test3r bench` measures in one run: the pair (and with `ttt` one Test3R step), each
// with the peak resident memory it reached, and both matrix rates of the device as yardsticks.
struct NetworkBenchOptions {
  int64_t height = 0, width = 0;
  int iters = 3;
  bool ttt = false;
  int64_t prompt_length = 32;
  // When set: after the timings, one more pair (and Test3R step) under LibTorch's profiler,
  // written there as a Chrome trace (chrome://tracing, Perfetto).
  std::string trace_path;
};
struct NetworkBenchReport {
  NetworkBenchOptions options;
  std::string dtype;  // the one the network ran in (fp32, bf16, fp16)
  std::string device;
  int threads = 0;
  PairStages pair;
  double pair_peak_rss_mb = 0;
  std::optional<TttStepTimes> ttt;
  double matmul_gflops_fp32 = 0, matmul_gflops_bf16 = 0;
  CpuInfo cpu;
};
NetworkBenchReport RunNetworkBench(model::Dust3r& net, const std::string& dtype,
                                   const NetworkBenchOptions& options);
// The `bench --json` contract: pair_seconds, ttt_step_seconds and naive_ttt_step_seconds (with
// ttt), dtype, matmul_gflops_fp32, matmul_gflops_bf16, pair_peak_rss_mb, ttt_peak_rss_mb (with
// ttt), cpu {model, flags, native_bf16}, and the per-stage seconds; pair_gflop and, for bf16
// and bf16-all runs, the shares of it on bf16 operands (bf16_flop_share) and in attention within
// that (bf16_attention_flop_share), 0 otherwise; with ttt also ttt_fast_step_seconds,
// ttt_fast_peak_rss_mb and naive_ttt_peak_rss_mb.
std::string NetworkBenchJson(const NetworkBenchReport& report, const model::ModelConfig& config);
// The text `test3r bench` prints: CPU and both matrix rates, then the stage tables.
std::string FormatNetworkBench(const NetworkBenchReport& report, const model::ModelConfig& config);

}  // namespace test3r::perf
