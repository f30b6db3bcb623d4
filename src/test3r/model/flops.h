#pragma once

// Analytic multiply-add counts (2 FLOPs each) of the network's stages, for benchmark GFLOP/s.

#include <cstdint>

#include "test3r/model/config.h"

namespace test3r::model {

double EncoderFlops(const ModelConfig& c, int64_t height, int64_t width);  // one image
double DecoderFlops(const ModelConfig& c, int64_t height,
                    int64_t width);                                     // both branches, one pair
double HeadFlops(const ModelConfig& c, int64_t height, int64_t width);  // one head

}  // namespace test3r::model
