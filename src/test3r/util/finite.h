#pragma once

// Non-finite values in inputs (an Inf in a checkpoint, NaN in a pairs file) otherwise surface much
// later as NaN cameras or a failed SVD that names nothing: readers refuse them where they load.

#include <ATen/core/Tensor.h>

#include <string>

namespace test3r {

// Error "<what>: non-finite value <v> at index [i, j, ...]" for the first NaN or Inf of a floating
// tensor (any device, any floating dtype); integer tensors always pass.
void CheckFinite(const at::Tensor& t, const std::string& what);

// The same, and also refuses values <= 0 (confidences, which are 1 + exp(x) upstream).
void CheckPositive(const at::Tensor& t, const std::string& what);

}  // namespace test3r
