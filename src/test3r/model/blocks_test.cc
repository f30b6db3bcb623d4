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

// A bf16 product as oneDNN's bf16 kernels compute it, on every CPU: exact products, float32
// sums, one rounding of the result. LibTorch 1.13 without AVX-512 sums in bf16 instead (7 %
// relative error at K = 4096).
TEST(Matmul, Bf16ProductsSumInFloat32) {
  torch::manual_seed(3);
  const at::Tensor a = torch::randn({64, 4096}).to(torch::kBFloat16);
  const at::Tensor b = torch::randn({4096, 48}).to(torch::kBFloat16);
  const at::Tensor exact = torch::matmul(a.to(torch::kFloat64), b.to(torch::kFloat64));
  const at::Tensor ours = Matmul(a, b);
  EXPECT_EQ(ours.scalar_type(), torch::kBFloat16);
  const double err = ((ours.to(torch::kFloat64) - exact).norm() / exact.norm()).item<double>();
  EXPECT_LE(err, std::ldexp(1.0, -8)) << "relative error " << err;
}

// Attention on bf16 q, k, v (Test3R under mixed precision): the softmax runs in float32, and the
// recomputing backward gives the plain float32 expression's gradients within bf16 rounding.
TEST(ScaledDotProductAttention, Bf16MatchesFloat32WithinRounding) {
  torch::manual_seed(5);
  auto bf16_values = [](std::vector<int64_t> shape) {
    return torch::randn(shape).to(torch::kBFloat16).to(torch::kFloat32);
  };
  const at::Tensor q32 = bf16_values({1, 2, 300, 16}).requires_grad_(),
                   k32 = bf16_values({1, 2, 300, 16}).requires_grad_(),
                   v32 = bf16_values({1, 2, 300, 16}).requires_grad_();
  const at::Tensor dout = bf16_values({1, 2, 300, 16});
  const at::Tensor plain =
      torch::matmul((torch::matmul(q32, k32.transpose(-2, -1)) / 4.0).softmax(-1), v32);
  const auto expected = torch::autograd::grad({plain}, {q32, k32, v32}, {dout});
  const at::Tensor q = q32.detach().to(torch::kBFloat16).requires_grad_(),
                   k = k32.detach().to(torch::kBFloat16).requires_grad_(),
                   v = v32.detach().to(torch::kBFloat16).requires_grad_();
  const at::Tensor ours = ScaledDotProductAttention(q, k, v);
  EXPECT_EQ(ours.scalar_type(), torch::kBFloat16);
  auto relative = [](const at::Tensor& x, const at::Tensor& ref) {
    return ((x.to(torch::kFloat64) - ref.to(torch::kFloat64)).norm() / ref.norm()).item<double>();
  };
  EXPECT_LE(relative(ours, plain), 0.01);
  const auto got = torch::autograd::grad({ours}, {q, k, v}, {dout.to(torch::kBFloat16)});
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(got[i].scalar_type(), torch::kBFloat16);
    EXPECT_LE(relative(got[i], expected[i]), 0.02) << "input " << i;
  }
}

}  // namespace
}  // namespace test3r::model
