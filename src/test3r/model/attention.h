#pragma once

// Fused CPU attention: softmax(q k^T * scale) v without the N x M probability matrix. Each task
// takes a tile of query rows of one head against blocks of keys (register-blocked products, an
// online softmax with float32 statistics, float32 accumulation of P v); the backward pass
// recomputes the probabilities tile by tile from the saved log-sum-exp (FlashAttention-2).

#include <ATen/core/Tensor.h>

namespace test3r::model {

// Which kernels the fused attention runs: the best this CPU has (AVX2 + FMA where present), or
// the portable ones (same algorithm, compiler-vectorised), which tests compare against.
enum class AttentionKernels { kBest, kPortable };

// Whether FusedAttention takes these tensors: CPU, 4-d, all float32 or all bf16.
bool FusedAttentionSupports(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v);

// q: [B, heads, N, hd]; k, v: [B, heads, M, hd] (any strides, M >= 1). The result is in q's
// dtype (bf16 inputs are multiplied in float32 and rounded once, like Matmul in blocks.h). With
// grad mode on and an input that requires grad, autograd runs the fused backward.
at::Tensor FusedAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                          double scale, AttentionKernels kernels = AttentionKernels::kBest);

// The forward pass alone: the output and the per-row natural log-sum-exp of the scaled scores,
// float32 [B, heads, N].
struct FusedAttentionResult {
  at::Tensor out, logsumexp;
};
FusedAttentionResult FusedAttentionForward(const at::Tensor& q, const at::Tensor& k,
                                           const at::Tensor& v, double scale,
                                           AttentionKernels kernels = AttentionKernels::kBest);

}  // namespace test3r::model
