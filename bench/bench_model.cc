// Google Benchmark timings of the network stages on a small random architecture (and the
// full-size ViT-L/DPT one with TEST3R_BENCH_FULL=1).

#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cmath>
#include <cstdlib>

#include "test3r/model/attention.h"
#include "test3r/model/blocks.h"
#include "test3r/model/dust3r.h"
#include "test3r/model/flops.h"
#include "test3r/model/runtime.h"
#include "test3r/model/weights.h"
#include "test3r/util/memory.h"
#include "test3r/util/threads.h"

namespace {

using test3r::model::Dust3r;
using test3r::model::ModelConfig;

ModelConfig Config(bool full) {
  nlohmann::json j = {{"head_type", "dpt"}, {"pos_embed", "RoPE100"}, {"landscape_only", false}};
  if (full) {
    j.update({{"enc_embed_dim", 1024},
              {"enc_depth", 24},
              {"enc_num_heads", 16},
              {"dec_embed_dim", 768},
              {"dec_depth", 12},
              {"dec_num_heads", 12}});
  } else {
    j.update({{"enc_embed_dim", 192},
              {"enc_depth", 4},
              {"enc_num_heads", 3},
              {"dec_embed_dim", 128},
              {"dec_depth", 12},
              {"dec_num_heads", 4}});
  }
  return ModelConfig::FromJson(j, "bench");
}

Dust3r& Model() {
  static Dust3r model =
      test3r::model::RandomModel(Config(std::getenv("TEST3R_BENCH_FULL") != nullptr));
  return model;
}

// The encoder of two images at H x W with each CPU attention (range(2): 1 = test3r's fused
// kernel, 0 = LibTorch's: at::scaled_dot_product_attention on LibTorch 2.x), so that one process
// compares the two, interleaved if asked (--benchmark_repetitions=N
// --benchmark_enable_random_interleaving=true), and the machine's drift does not decide.
void BM_Encoder(benchmark::State& state) {
  torch::NoGradGuard no_grad;
  const int64_t H = state.range(0), W = state.range(1);
  const bool fused = state.range(2) != 0;
  at::Tensor img = torch::rand({2, 3, H, W});
  test3r::model::SetCpuAttention(fused ? test3r::model::CpuAttention::kFused
                                       : test3r::model::CpuAttention::kLibTorch);
  for (auto _ : state) benchmark::DoNotOptimize(Model()->encode(img).tokens);
  test3r::model::SetCpuAttention(test3r::model::CpuAttention::kFused);
  state.SetLabel(fused ? "fused" : "libtorch");
  state.counters["GFLOP/s"] =
      benchmark::Counter(2 * test3r::model::EncoderFlops(Model()->config(), H, W) / 1e9,
                         benchmark::Counter::kIsIterationInvariantRate);
}

void BM_DecoderAndHeads(benchmark::State& state) {
  torch::NoGradGuard no_grad;
  const int64_t H = state.range(0), W = state.range(1);
  auto e = Model()->encode(torch::rand({1, 3, H, W}));
  for (auto _ : state) {
    auto d = Model()->decode(e, e);
    benchmark::DoNotOptimize(Model()->head(1, d.view1, H, W).pts3d);
    benchmark::DoNotOptimize(Model()->head(2, d.view2, H, W).pts3d);
  }
}

BENCHMARK(BM_Encoder)
    ->ArgsProduct({{384}, {512}, {1, 0}})
    ->ArgsProduct({{224}, {224}, {1, 0}})
    ->ArgNames({"H", "W", "fused"})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DecoderAndHeads)->Args({384, 512})->Args({224, 224})->Unit(benchmark::kMillisecond);

// Attention alone at ViT-L's shape (B = 2, 16 heads, hd 64) for N = M tokens: the fused CPU
// kernel (range(1) = 1) against the unfused matmul + float32 softmax + matmul (range(1) = 0).
// FLOPs: the two products, 4 B heads N M hd.
void BM_Attention(benchmark::State& state) {
  torch::NoGradGuard no_grad;
  const int64_t batch = 2, heads = 16, hd = 64, tokens = state.range(0);
  const bool fused = state.range(1) != 0;
  // q, k, v as the blocks make them: permuted views of [B, N, heads, hd].
  auto tokens_of = [&] { return torch::randn({batch, tokens, heads, hd}).permute({0, 2, 1, 3}); };
  const at::Tensor q = tokens_of(), k = tokens_of(), v = tokens_of();
  const double scale = 1.0 / std::sqrt(static_cast<double>(hd));
  for (auto _ : state) {
    benchmark::DoNotOptimize(fused ? test3r::model::FusedAttention(q, k, v, scale)
                                   : test3r::model::UnfusedAttention(q, k, v, scale));
  }
  state.SetLabel(fused ? "fused" : "matmul+softmax");
  state.counters["GFLOP/s"] = benchmark::Counter(4.0 * batch * heads * tokens * tokens * hd / 1e9,
                                                 benchmark::Counter::kIsIterationInvariantRate);
}

// The fp32 GEMM rate the attention is measured against: at::mm of n x n by n x n.
void BM_Sgemm(benchmark::State& state) {
  torch::NoGradGuard no_grad;
  const int64_t n = state.range(0);
  const at::Tensor a = torch::randn({n, n}), b = torch::randn({n, n});
  for (auto _ : state) benchmark::DoNotOptimize(at::mm(a, b));
  state.counters["GFLOP/s"] =
      benchmark::Counter(2.0 * n * n * n / 1e9, benchmark::Counter::kIsIterationInvariantRate);
}

BENCHMARK(BM_Attention)
    ->ArgsProduct({{196, 768, 1536}, {0, 1}})
    ->ArgNames({"tokens", "fused"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_Sgemm)->Arg(1024)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  test3r::EnsurePassiveOpenMpWait(argv);
  // The thread pools and allocator as the CLI sets them: LibTorch 1.13 alone would take half the
  // cores, and fresh pages for every large tensor would be timed with the ops.
  test3r::model::ApplyThreads(test3r::model::RuntimeOptions{});
  test3r::TuneMallocForTensorLoops();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
