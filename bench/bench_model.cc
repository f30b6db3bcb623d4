// Google Benchmark timings of the network stages on a small random architecture (and the
// full-size ViT-L/DPT one with TEST3R_BENCH_FULL=1).

#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cstdlib>

#include "test3r/model/dust3r.h"
#include "test3r/model/flops.h"
#include "test3r/model/weights.h"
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

void BM_Encoder(benchmark::State& state) {
  torch::NoGradGuard no_grad;
  const int64_t H = state.range(0), W = state.range(1);
  at::Tensor img = torch::rand({2, 3, H, W});
  for (auto _ : state) benchmark::DoNotOptimize(Model()->encode(img).tokens);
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

BENCHMARK(BM_Encoder)->Args({384, 512})->Args({224, 224})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DecoderAndHeads)->Args({384, 512})->Args({224, 224})->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  test3r::EnsurePassiveOpenMpWait(argv);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
