#pragma once

// Transformer building blocks of CroCo/DUSt3R, with upstream's parameter names.

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>

namespace test3r::model {

// 2-D rotary embedding tables for one set of token positions: the head dim is split in halves,
// the first rotated by the y position, the second by x (croco's RoPE2D, frequency base `freq`).
// Each half is rotated as pairs of quarters (a, b) -> (a cos - b sin, b cos + a sin), so with
// the quarters of a token swapped pairwise, t' = (b, a, d, c), rope(t) = t * cos + t' * sin.
struct RopeTables {
  at::Tensor cos;  // [B, 1, N, head_dim]: (cos_y, cos_y, cos_x, cos_x) by quarter
  at::Tensor sin;  // [B, 1, N, head_dim]: (-sin_y, sin_y, -sin_x, sin_x)
  bool defined() const { return cos.defined(); }
};

// positions: [B, N, 2] integer (y, x). Tables are in `dtype` on the positions' device.
RopeTables MakeRopeTables(const at::Tensor& positions, int64_t head_dim, double freq,
                          at::ScalarType dtype);
// tokens: [B, heads, N, head_dim].
at::Tensor ApplyRope(const at::Tensor& tokens, const RopeTables& rope);

class MlpImpl : public torch::nn::Module {
 public:
  MlpImpl(int64_t dim, int64_t hidden, int64_t out = -1);  // out defaults to dim
  at::Tensor forward(const at::Tensor& x);
  torch::nn::Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Mlp);

class AttentionImpl : public torch::nn::Module {
 public:
  AttentionImpl(int64_t dim, int64_t num_heads);
  at::Tensor forward(const at::Tensor& x, const RopeTables& rope);
  torch::nn::Linear qkv{nullptr}, proj{nullptr};
  int64_t num_heads;
};
TORCH_MODULE(Attention);

class CrossAttentionImpl : public torch::nn::Module {
 public:
  CrossAttentionImpl(int64_t dim, int64_t num_heads);
  at::Tensor forward(const at::Tensor& query, const at::Tensor& memory, const RopeTables& qrope,
                     const RopeTables& krope);
  torch::nn::Linear projq{nullptr}, projk{nullptr}, projv{nullptr}, proj{nullptr};
  int64_t num_heads;
};
TORCH_MODULE(CrossAttention);

// Pre-norm ViT block: x += attn(norm1(x)); x += mlp(norm2(x)).
class BlockImpl : public torch::nn::Module {
 public:
  BlockImpl(int64_t dim, int64_t num_heads, int64_t mlp_dim);
  at::Tensor forward(const at::Tensor& x, const RopeTables& rope);
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  Attention attn{nullptr};
  Mlp mlp{nullptr};
};
TORCH_MODULE(Block);

// x += attn(norm1(x)); x += cross_attn(norm2(x), norm_y(y)); x += mlp(norm3(x)).
class DecoderBlockImpl : public torch::nn::Module {
 public:
  DecoderBlockImpl(int64_t dim, int64_t num_heads, int64_t mlp_dim, bool norm_memory);
  at::Tensor forward(const at::Tensor& x, const at::Tensor& y, const RopeTables& xrope,
                     const RopeTables& yrope);
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr}, norm3{nullptr}, norm_y{nullptr};
  Attention attn{nullptr};
  CrossAttention cross_attn{nullptr};
  Mlp mlp{nullptr};
};
TORCH_MODULE(DecoderBlock);

// Whether bf16 products of `t` must run in float32 to be bf16 products at all: without AVX-512,
// LibTorch's CPU bf16 matmul and convolution skip oneDNN and accumulate in bf16 (relative error
// 1 % at K = 64, 7 % at K = 4096, against 0.3 % with float32 accumulation), and run at a few
// GFLOP/s. There they run in float32 on the bf16 operands and round the result to bf16, which is
// what oneDNN's bf16 kernels (AVX512-BF16, AMX) compute.
bool Bf16ProductsInFloat(const at::Tensor& t);
// a @ b in a's dtype (both bf16 or both not), as a native bf16 kernel computes it.
at::Tensor Matmul(const at::Tensor& a, const at::Tensor& b);

// softmax(q k^T * scale) v over [B, heads, N, head_dim] queries and [B, heads, M, head_dim] keys
// and values, scale = 1 / sqrt(head_dim): the fused kernel of attention.h where it applies
// (UsesFusedAttention: CPU float32 / bf16), UnfusedAttention elsewhere (CUDA).
at::Tensor ScaledDotProductAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v);

// Time and FLOPs (4 B heads N M head_dim per call: q k^T and p v) of ScaledDotProductAttention
// while installed: test3r bench's attention row. One installed at a time, used from one thread.
struct AttentionStats {
  double seconds = 0, gflop = 0;
  int64_t calls = 0;
};
void SetAttentionStats(AttentionStats* stats);  // nullptr: none (the default)

// Which kernel ScaledDotProductAttention gives the CPU float32 / bf16 inputs that the fused
// kernel takes: that kernel (the default), or LibTorch's own (UnfusedAttention), so that a
// benchmark can compare the two in one process. Process-wide; set it before the model runs.
enum class CpuAttention { kFused, kLibTorch };
void SetCpuAttention(CpuAttention which);
bool UsesFusedAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v);
// ATen's attention: at::scaled_dot_product_attention on LibTorch >= 2; before, q k^T, a float32
// softmax and P v, differentiated by autograd (it keeps the N x M probabilities).
at::Tensor UnfusedAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                            double scale);

}  // namespace test3r::model
