#pragma once

// Analytic multiply-add counts (2 FLOPs each) of the network's stages, for benchmark GFLOP/s.

#include <cstdint>

#include "test3r/model/config.h"

namespace test3r::model {

double EncoderFlops(const ModelConfig& c, int64_t height, int64_t width);  // one image
double DecoderFlops(const ModelConfig& c, int64_t height,
                    int64_t width);                                     // both branches, one pair
double HeadFlops(const ModelConfig& c, int64_t height, int64_t width);  // one head
// One pair: both images encoded, both decoders, both heads.
double PairFlops(const ModelConfig& c, int64_t height, int64_t width);

// Where a pair's FLOPs run after Dust3r::set_matmul_dtype(bf16, heads).
struct Bf16FlopShares {
  // On bf16 operands with float32 sums: the blocks' products, with `heads` the heads' too.
  double bf16 = 0;
  // The attention products within `bf16` (q k^T and p v): the fused kernel widens the bf16
  // values to float32 in its own microkernels, so they run at the float32 rate.
  double attention = 0;
  double float32() const { return 1 - bf16; }  // the embeddings (and heads)
};
Bf16FlopShares Bf16PairFlopShares(const ModelConfig& c, int64_t height, int64_t width, bool heads);

}  // namespace test3r::model
