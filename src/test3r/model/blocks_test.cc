#include "test3r/model/blocks.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

namespace test3r::model {
namespace {

// Gradients of attention (self and cross, more query rows than one backward slice) against
// autograd through the plain expression.
TEST(ScaledDotProductAttention, GradientsMatchThePlainExpression) {
  torch::manual_seed(11);
  for (int64_t keys : {300, 77}) {
    const at::Tensor q = torch::randn({2, 3, 300, 16}, torch::requires_grad());
    const at::Tensor k = torch::randn({2, 3, keys, 16}, torch::requires_grad());
    const at::Tensor v = torch::randn({2, 3, keys, 16}, torch::requires_grad());
    const at::Tensor dout = torch::randn({2, 3, 300, 16});
    const at::Tensor plain =
        torch::matmul((torch::matmul(q, k.transpose(-2, -1)) / 4.0).softmax(-1), v);
    const auto expected = torch::autograd::grad({plain}, {q, k, v}, {dout});
    const at::Tensor ours = ScaledDotProductAttention(q, k, v);
    EXPECT_LE((ours - plain).abs().max().item<double>(), 1e-5);
    const auto got = torch::autograd::grad({ours}, {q, k, v}, {dout});
    for (int i = 0; i < 3; ++i) {
      const double scale = expected[i].abs().max().item<double>();
      EXPECT_LE((got[i] - expected[i]).abs().max().item<double>(), 1e-5 * scale)
          << "input " << i << ", " << keys << " keys";
    }
  }
}

}  // namespace
}  // namespace test3r::model
