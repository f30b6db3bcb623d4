#include "test3r/model/heads.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

namespace test3r::model {
namespace {

namespace nn = torch::nn;

// The head layers in bf16 compute what oneDNN's bf16 kernels compute, on every CPU: exact
// products of the bf16 operands, float32 sums, one rounding of the result. LibTorch 1.13's own
// bf16 convolution without AVX-512 sums in bf16 (several % at these K).
double RelativeError(const at::Tensor& ours, const at::Tensor& exact) {
  return ((ours.to(torch::kFloat64) - exact).norm() / exact.norm()).item<double>();
}

at::Tensor Bf16Values(std::vector<int64_t> shape) {
  return torch::randn(shape).to(torch::kBFloat16).to(torch::kFloat64);
}

TEST(LayerForward, Bf16ConvolutionSumsInFloat32) {
  torch::manual_seed(7);
  nn::Conv2d conv(nn::Conv2dOptions(256, 32, 3).padding(1));  // K = 2304
  conv->to(torch::kBFloat16);
  const at::Tensor x = Bf16Values({1, 256, 12, 10});
  const at::Tensor exact =
      at::conv2d(x, conv->weight.to(torch::kFloat64), conv->bias.to(torch::kFloat64), 1, 1);
  const at::Tensor ours = LayerForward(*conv, x.to(torch::kFloat32));  // rounds its input
  EXPECT_EQ(ours.scalar_type(), torch::kBFloat16);
  const double err = RelativeError(ours, exact);
  EXPECT_LE(err, std::ldexp(1.0, -8)) << "relative error " << err;
}

TEST(LayerForward, Bf16TransposedConvolutionSumsInFloat32) {
  torch::manual_seed(8);
  nn::ConvTranspose2d up(nn::ConvTranspose2dOptions(512, 16, 4).stride(4));
  up->to(torch::kBFloat16);
  const at::Tensor x = Bf16Values({1, 512, 3, 5});
  const at::Tensor exact =
      at::conv_transpose2d(x, up->weight.to(torch::kFloat64), up->bias.to(torch::kFloat64), 4);
  const at::Tensor ours = LayerForward(*up, x.to(torch::kBFloat16));
  EXPECT_EQ(ours.scalar_type(), torch::kBFloat16);
  EXPECT_EQ(ours.sizes(), exact.sizes());
  const double err = RelativeError(ours, exact);
  EXPECT_LE(err, std::ldexp(1.0, -8)) << "relative error " << err;
}

TEST(LayerForward, Bf16LinearSumsInFloat32) {
  torch::manual_seed(9);
  nn::Linear linear(2048, 64);
  linear->to(torch::kBFloat16);
  const at::Tensor x = Bf16Values({2, 30, 2048});
  const at::Tensor exact =
      at::linear(x, linear->weight.to(torch::kFloat64), linear->bias.to(torch::kFloat64));
  const at::Tensor ours = LayerForward(*linear, x.to(torch::kFloat32));
  EXPECT_EQ(ours.scalar_type(), torch::kBFloat16);
  const double err = RelativeError(ours, exact);
  EXPECT_LE(err, std::ldexp(1.0, -8)) << "relative error " << err;
}

// Float32 layers are the module's own forward, bit for bit.
TEST(LayerForward, Float32IsTheModulesForward) {
  torch::manual_seed(10);
  nn::Conv2d conv(nn::Conv2dOptions(8, 4, 3).stride(2).padding(1));
  nn::ConvTranspose2d up(nn::ConvTranspose2dOptions(8, 4, 2).stride(2));
  nn::Linear linear(8, 5);
  const at::Tensor x = torch::randn({2, 8, 6, 7});
  EXPECT_TRUE(torch::equal(LayerForward(*conv, x), conv(x)));
  EXPECT_TRUE(torch::equal(LayerForward(*up, x), up(x)));
  const at::Tensor rows = torch::randn({3, 4, 8});
  EXPECT_TRUE(torch::equal(LayerForward(*linear, rows), linear(rows)));
}

}  // namespace
}  // namespace test3r::model
