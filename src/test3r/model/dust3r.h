#pragma once

// The DUSt3R network (AsymmetricCroCo3DStereo) with upstream's parameter names. encode / decode /
// head are separate calls so that callers can cache encoder tokens (one encoding per image and
// pass) and skip heads whose output they do not need.

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>

#include <memory>
#include <vector>

#include "test3r/model/blocks.h"
#include "test3r/model/checkpoint.h"
#include "test3r/model/config.h"
#include "test3r/model/heads.h"
#include "test3r/model/prompts.h"

namespace test3r::model {

struct Encoded {
  at::Tensor tokens;     // [B, N, enc_dim] after enc_norm
  at::Tensor positions;  // [B, N, 2] (y, x) token grid positions, int64
  int64_t height = 0, width = 0;
  at::Tensor patch_embed;  // [B, N, enc_dim] (kept only when asked, for parity tests)

  // Views begin..end of the batch (views of the same storage; patch_embed is not kept).
  Encoded Slice(int64_t begin, int64_t end) const;
  // Encodings of one token grid concatenated along the batch, in order (a single part is
  // returned as it is).
  static Encoded Cat(const std::vector<Encoded>& parts);
};

struct Decoded {
  LayerTokens view1, view2;  // dec_depth + 1 tensors each (see heads.h)
};

struct PairOutput {
  HeadOutput view1;  // pts3d of view 1 in camera 1
  HeadOutput view2;  // pts3d of view 2 in camera 1 (upstream's pts3d_in_other_view)
};

class PatchEmbedImpl : public torch::nn::Module {
 public:
  PatchEmbedImpl(int64_t patch_size, int64_t dim);
  at::Tensor forward(const at::Tensor& images);  // [B,3,H,W] -> [B, N, dim]
  torch::nn::Conv2d proj{nullptr};
  int64_t patch_size;
};
TORCH_MODULE(PatchEmbed);

class Dust3rImpl : public torch::nn::Module {
 public:
  explicit Dust3rImpl(const ModelConfig& config);

  // images [B,3,H,W] with H, W multiples of the patch size (any orientation; never transposed).
  Encoded encode(const at::Tensor& images, bool keep_patch_embed = false);
  Decoded decode(const Encoded& view1, const Encoded& view2);
  // head 1 or 2 on that view's decoder tokens.
  HeadOutput head(int which, const LayerTokens& tokens, int64_t height, int64_t width);
  // The whole forward of upstream's model(view1, view2); same-size views are encoded as one batch.
  PairOutput forward(const at::Tensor& img1, const at::Tensor& img2);

  const ModelConfig& config() const { return config_; }

  // Test3R prompts used by encode(); not registered as parameters (never in checkpoints). Zero-
  // length prompts leave the network exactly as without prompts.
  void set_prompts(Prompts prompts) { prompts_ = std::move(prompts); }
  void clear_prompts() { prompts_ = Prompts{}; }
  const Prompts& prompts() const { return prompts_; }
  Prompts& mutable_prompts() { return prompts_; }
  // Activation checkpointing while autograd records (Test3R tuning): encoder blocks, decoder
  // block pairs and heads keep only their inputs and are recomputed in backward, for about a
  // quarter of the memory and one more forward. Gradients then reach the inputs and prompts
  // only, so the network's weights must be frozen (an Error otherwise).
  void set_checkpointing(bool on);
  bool checkpointing() const { return checkpointing_; }
  // Mixed precision: the linear layers of the encoder and decoder blocks in `dtype`, e.g. bf16,
  // and with `heads` (bf16 only) every convolution, transposed convolution and linear of the
  // heads too (heads.h, LayerForward); the residual streams (also the heads' sums and
  // upsampling), LayerNorm, softmax, the embeddings and the post-processing stay float32.
  void set_matmul_dtype(at::ScalarType dtype, bool heads = false);
  // Token grid positions (y, x) for an h x w token grid, [B, h*w, 2] int64.
  static at::Tensor GridPositions(int64_t batch, int64_t h, int64_t w, const at::Device& device);

  PatchEmbed patch_embed{nullptr};
  torch::nn::ModuleList enc_blocks{nullptr};
  torch::nn::LayerNorm enc_norm{nullptr};
  torch::nn::Linear decoder_embed{nullptr};
  torch::nn::ModuleList dec_blocks{nullptr}, dec_blocks2{nullptr};
  torch::nn::LayerNorm dec_norm{nullptr};
  at::Tensor
      mask_token;  // CroCo's pre-training mask token: in the checkpoints, unused at inference
  std::shared_ptr<HeadImpl> downstream_head1, downstream_head2;

 private:
  // Runs the encoder blocks with the prompt tokens in front of the patches.
  at::Tensor EncodeWithPrompts(const at::Tensor& patches, const at::Tensor& positions);

  at::ScalarType MatmulDtype() const;  // the blocks' product dtype (bf16 when mixed)
  // Whether segments are checkpointed now: set_checkpointing is on and autograd records.
  bool Recomputing() const;
  // fn(inputs), checkpointed when Recomputing().
  std::vector<at::Tensor> RunSegment(const Segment& fn, const std::vector<at::Tensor>& inputs);

  ModelConfig config_;
  Prompts prompts_;
  bool checkpointing_ = false;
};
TORCH_MODULE(Dust3r);

// Parameter count with aliased tensors counted once, per part.
struct ParameterCounts {
  int64_t patch_embed = 0, encoder = 0, decoder = 0, head1 = 0, head2 = 0, other = 0;
  int64_t total() const { return patch_embed + encoder + decoder + head1 + head2 + other; }
};
ParameterCounts CountParameters(torch::nn::Module& module);

}  // namespace test3r::model
