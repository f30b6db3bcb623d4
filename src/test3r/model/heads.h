#pragma once

// Prediction heads of DUSt3R (linear, DPT) and MASt3R (DPT + local-feature MLP), upstream names.

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/pimpl.h>

#include <vector>

#include "test3r/model/blocks.h"
#include "test3r/model/config.h"

namespace test3r::model {

// Pointmap and confidence from a raw head output [B, C, H, W] (channels x, y, z[, conf, ...]).
struct HeadOutput {
  at::Tensor pts3d;  // [B, H, W, 3]
  at::Tensor conf;   // [B, H, W] (undefined if the model has no confidence)
  at::Tensor
      raw;  // the raw head output (for parity tests); [B, C, H, W] (DPT) or [B, N, C] (linear)
};

HeadOutput PostProcess(const at::Tensor& raw_bchw, const ModelConfig& config);

// Decoder tokens handed to a head: [encoder output, decoder block 1..D outputs], the last one after
// dec_norm (upstream's final_output list; the DPT head picks its hooks from it).
using LayerTokens = std::vector<at::Tensor>;

class HeadImpl : public torch::nn::Module {
 public:
  virtual at::Tensor forward_raw(const LayerTokens& tokens, int64_t height, int64_t width) = 0;
};

class LinearHeadImpl : public HeadImpl {
 public:
  explicit LinearHeadImpl(const ModelConfig& config);
  at::Tensor forward_raw(const LayerTokens& tokens, int64_t height, int64_t width) override;
  torch::nn::Linear proj{nullptr};
  int64_t patch_size;
};
TORCH_MODULE(LinearHead);

// RCU(x) = conv2(relu(conv1(relu(x)))) + x
class ResidualConvUnitImpl : public torch::nn::Module {
 public:
  explicit ResidualConvUnitImpl(int64_t features);
  at::Tensor forward(const at::Tensor& x);
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr};
};
TORCH_MODULE(ResidualConvUnit);

class FeatureFusionImpl : public torch::nn::Module {
 public:
  explicit FeatureFusionImpl(int64_t features);
  at::Tensor forward(const at::Tensor& x0, const at::Tensor& x1 = {});
  torch::nn::Conv2d out_conv{nullptr};
  ResidualConvUnit resConfUnit1{nullptr}, resConfUnit2{nullptr};
};
TORCH_MODULE(FeatureFusion);

// croco's DPTOutputAdapter as fixed by dust3r (DPTOutputAdapter_fix).
class DptAdapterImpl : public torch::nn::Module {
 public:
  DptAdapterImpl(const DptDims& dims, int64_t num_channels, int64_t patch_size);
  at::Tensor forward(const LayerTokens& tokens, int64_t height, int64_t width);
  torch::nn::ModuleList act_postprocess{nullptr};
  std::shared_ptr<torch::nn::Module> scratch;
  std::vector<torch::nn::Conv2d> layer_rn;
  std::vector<FeatureFusion> refinenet;
  torch::nn::Sequential head{nullptr};
  DptDims dims;
  int64_t patch_size;
};
TORCH_MODULE(DptAdapter);

class DptHeadImpl : public HeadImpl {
 public:
  explicit DptHeadImpl(const ModelConfig& config);
  at::Tensor forward_raw(const LayerTokens& tokens, int64_t height, int64_t width) override;
  DptAdapter dpt{nullptr};
  // MASt3R (catmlp+dpt): the local-feature MLP on [encoder, decoder] tokens; loaded, not evaluated
  // for pointmaps.
  Mlp head_local_features{nullptr};
};
TORCH_MODULE(DptHead);

std::shared_ptr<HeadImpl> MakeHead(const ModelConfig& config);

// A head layer's forward in its weight dtype: bf16 weights (Dust3r::set_matmul_dtype) give a bf16
// result as a native bf16 kernel computes it (bf16 operands, float32 sums, one rounding), also
// where LibTorch's own kernel would sum in bf16 (Bf16ProductsInFloat); float32 weights run the
// module's forward unchanged.
at::Tensor LayerForward(torch::nn::Conv2dImpl& conv, const at::Tensor& x);
at::Tensor LayerForward(torch::nn::ConvTranspose2dImpl& conv, const at::Tensor& x);
at::Tensor LayerForward(torch::nn::LinearImpl& linear, const at::Tensor& x);

}  // namespace test3r::model
