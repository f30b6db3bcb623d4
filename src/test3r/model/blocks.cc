#include "test3r/model/blocks.h"

#include <torch/torch.h>

#include <atomic>
#include <chrono>
#include <cmath>

#include "test3r/model/attention.h"
#include "test3r/model/runtime.h"
#include "test3r/util/cpu.h"
#include "test3r/util/progress.h"

namespace test3r::model {

namespace F = torch::nn::functional;

constexpr double kLayerNormEps = 1e-6;  // CroCo's partial(nn.LayerNorm, eps=1e-6)

bool Bf16ProductsInFloat(const at::Tensor& t) {
  // LibTorch 1.13 hands CPU bf16 products to oneDNN only with AVX-512 (BW, VL and DQ).
  return t.scalar_type() == at::kBFloat16 && t.is_cpu() && !HostCpu().avx512f;
}

at::Tensor Matmul(const at::Tensor& a, const at::Tensor& b) {
  if (!Bf16ProductsInFloat(a)) return torch::matmul(a, b);
  return torch::matmul(a.to(at::kFloat), b.to(at::kFloat)).to(a.scalar_type());
}

namespace {

// x @ w^T + b over the rows of x flattened to 2-D, as one addmm: the bias is added inside the
// GEMM (what upstream's nn.Linear gets on its contiguous 3-D inputs) rather than by matmul then a
// second pass over the output, which is what at::linear does for other shapes.
at::Tensor Linear(const at::Tensor& x, const at::Tensor& w, const at::Tensor& b) {
  const at::Tensor rows = x.reshape({-1, x.size(-1)});
  const at::Tensor out = b.defined() ? at::addmm(b, rows, w.t()) : at::mm(rows, w.t());
  std::vector<int64_t> sizes = x.sizes().vec();
  sizes.back() = w.size(0);
  return out.view(sizes);
}

// A matrix product in the layer's weight dtype (bf16 under mixed precision, where the caller's
// residual stream stays float32, as in PyTorch's autocast).
at::Tensor Project(torch::nn::Linear& layer, const at::Tensor& x) {
  const at::Tensor& w = layer->weight;
  if (!Bf16ProductsInFloat(w)) return Linear(x.to(w.scalar_type()), w, layer->bias);
  const at::Tensor b = layer->bias.defined() ? layer->bias.to(at::kFloat) : at::Tensor();
  return Linear(x.to(w.scalar_type()).to(at::kFloat), w.to(at::kFloat), b).to(w.scalar_type());
}

}  // namespace

RopeTables MakeRopeTables(const at::Tensor& positions, int64_t head_dim, double freq,
                          at::ScalarType dtype) {
  const int64_t half = head_dim / 2;  // each of y and x gets half of the head dim
  auto fopts = torch::TensorOptions().dtype(torch::kFloat32).device(positions.device());
  // Same float32 arithmetic as croco's RoPE2D.get_cos_sin: inv_freq = 1 / freq^(2i/half).
  at::Tensor inv_freq =
      1.0 / torch::pow(freq, torch::arange(0, half, 2, fopts) / static_cast<double>(half));
  const int64_t max_pos = positions.numel() ? positions.max().item<int64_t>() + 1 : 1;
  at::Tensor t = torch::arange(max_pos, fopts);
  at::Tensor freqs = torch::outer(t, inv_freq).to(dtype);  // [max_pos, quarter]
  at::Tensor cos = freqs.cos(), sin = freqs.sin();
  at::Tensor py = positions.select(-1, 0).to(torch::kLong);
  at::Tensor px = positions.select(-1, 1).to(torch::kLong);
  const at::Tensor cos_y = F::embedding(py, cos), sin_y = F::embedding(py, sin);
  const at::Tensor cos_x = F::embedding(px, cos), sin_x = F::embedding(px, sin);
  RopeTables r;
  r.cos = torch::cat({cos_y, cos_y, cos_x, cos_x}, -1).unsqueeze(1);
  r.sin = torch::cat({-sin_y, sin_y, -sin_x, sin_x}, -1).unsqueeze(1);
  return r;
}

at::Tensor ApplyRope(const at::Tensor& tokens, const RopeTables& rope) {
  std::vector<int64_t> quarters = tokens.sizes().vec();
  const int64_t head_dim = quarters.back();
  quarters.back() = 2;
  quarters.push_back(2);
  quarters.push_back(head_dim / 4);
  // (a, b, c, d) -> (b, a, d, c): one copy instead of croco's chunk / negate / cat per half.
  const at::Tensor swapped = tokens.reshape(quarters).flip(-2).reshape(tokens.sizes());
  return tokens * rope.cos + swapped * rope.sin;
}

#if TORCH_VERSION_MAJOR < 2
namespace {

// The unfused expression's probabilities, in float32 whatever the dtype of q and k: a bf16
// softmax over 800 keys loses the small weights.
at::Tensor AttentionProbabilities(const at::Tensor& q, const at::Tensor& k, double scale) {
  return Matmul(q, k.transpose(-2, -1)).to(at::kFloat).mul_(scale).softmax(-1);
}

}  // namespace
#endif

namespace {
std::atomic<CpuAttention> cpu_attention{CpuAttention::kFused};
}  // namespace

void SetCpuAttention(CpuAttention which) { cpu_attention = which; }

bool UsesFusedAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v) {
  return cpu_attention == CpuAttention::kFused && FusedAttentionSupports(q, k, v);
}

at::Tensor UnfusedAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                            double scale) {
#if TORCH_VERSION_MAJOR >= 2
  return at::scaled_dot_product_attention(q, k, v, {}, 0.0, false, scale);
#else
  return Matmul(AttentionProbabilities(q, k, scale).to(v.scalar_type()), v);
#endif
}

namespace {
AttentionStats* installed_attention_stats = nullptr;
}  // namespace

void SetAttentionStats(AttentionStats* stats) { installed_attention_stats = stats; }

at::Tensor ScaledDotProductAttention(const at::Tensor& q, const at::Tensor& k,
                                     const at::Tensor& v) {
  const double scale = 1.0 / std::sqrt(static_cast<double>(q.size(-1)));
  auto attend = [&] {
    if (!UsesFusedAttention(q, k, v)) return UnfusedAttention(q, k, v, scale);
    // Named in profiles (bench --trace), which otherwise see no op for the fused kernel.
    RECORD_FUNCTION("test3r::fused_attention", std::vector<c10::IValue>({q, k, v}));
    return FusedAttention(q, k, v, scale);
  };
  AttentionStats* stats = installed_attention_stats;
  if (stats == nullptr) return attend();
  const auto start = std::chrono::steady_clock::now();
  at::Tensor out = attend();
  SynchronizeDevice(out.device());
  stats->seconds += SecondsSince(start);
  stats->gflop += 4.0 * q.size(0) * q.size(1) * q.size(2) * k.size(2) * q.size(3) / 1e9;
  ++stats->calls;
  return out;
}

MlpImpl::MlpImpl(int64_t dim, int64_t hidden, int64_t out) {
  fc1 = register_module("fc1", torch::nn::Linear(dim, hidden));
  fc2 = register_module("fc2", torch::nn::Linear(hidden, out > 0 ? out : dim));
}

at::Tensor MlpImpl::forward(const at::Tensor& x) { return Project(fc2, F::gelu(Project(fc1, x))); }

AttentionImpl::AttentionImpl(int64_t dim, int64_t heads) : num_heads(heads) {
  qkv = register_module("qkv", torch::nn::Linear(dim, dim * 3));
  proj = register_module("proj", torch::nn::Linear(dim, dim));
}

at::Tensor AttentionImpl::forward(const at::Tensor& x, const RopeTables& rope) {
  const int64_t B = x.size(0), N = x.size(1), C = x.size(2);
  // [B, N, 3, heads, hd] -> [3, B, heads, N, hd]
  at::Tensor qkv_t =
      Project(qkv, x).reshape({B, N, 3, num_heads, C / num_heads}).permute({2, 0, 3, 1, 4});
  at::Tensor q = qkv_t[0], k = qkv_t[1], v = qkv_t[2];
  if (rope.defined()) {
    q = ApplyRope(q, rope);
    k = ApplyRope(k, rope);
  }
  at::Tensor out = ScaledDotProductAttention(q, k, v).transpose(1, 2).reshape({B, N, C});
  return Project(proj, out);
}

CrossAttentionImpl::CrossAttentionImpl(int64_t dim, int64_t heads) : num_heads(heads) {
  projq = register_module("projq", torch::nn::Linear(dim, dim));
  projk = register_module("projk", torch::nn::Linear(dim, dim));
  projv = register_module("projv", torch::nn::Linear(dim, dim));
  proj = register_module("proj", torch::nn::Linear(dim, dim));
}

at::Tensor CrossAttentionImpl::forward(const at::Tensor& query, const at::Tensor& memory,
                                       const RopeTables& qrope, const RopeTables& krope) {
  const int64_t B = query.size(0), Nq = query.size(1), C = query.size(2), Nk = memory.size(1);
  const int64_t hd = C / num_heads;
  at::Tensor q = Project(projq, query).reshape({B, Nq, num_heads, hd}).permute({0, 2, 1, 3});
  at::Tensor k = Project(projk, memory).reshape({B, Nk, num_heads, hd}).permute({0, 2, 1, 3});
  at::Tensor v = Project(projv, memory).reshape({B, Nk, num_heads, hd}).permute({0, 2, 1, 3});
  if (qrope.defined()) {
    q = ApplyRope(q, qrope);
    k = ApplyRope(k, krope);
  }
  at::Tensor out = ScaledDotProductAttention(q, k, v).transpose(1, 2).reshape({B, Nq, C});
  return Project(proj, out);
}

static torch::nn::LayerNorm MakeNorm(int64_t dim) {
  return torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim}).eps(kLayerNormEps));
}

BlockImpl::BlockImpl(int64_t dim, int64_t heads, int64_t mlp_dim) {
  norm1 = register_module("norm1", MakeNorm(dim));
  attn = register_module("attn", Attention(dim, heads));
  norm2 = register_module("norm2", MakeNorm(dim));
  mlp = register_module("mlp", Mlp(dim, mlp_dim));
}

at::Tensor BlockImpl::forward(const at::Tensor& x_in, const RopeTables& rope) {
  at::Tensor x = x_in + attn(norm1(x_in), rope);
  return x + mlp(norm2(x));
}

DecoderBlockImpl::DecoderBlockImpl(int64_t dim, int64_t heads, int64_t mlp_dim, bool norm_memory) {
  norm1 = register_module("norm1", MakeNorm(dim));
  attn = register_module("attn", Attention(dim, heads));
  cross_attn = register_module("cross_attn", CrossAttention(dim, heads));
  norm2 = register_module("norm2", MakeNorm(dim));
  norm3 = register_module("norm3", MakeNorm(dim));
  mlp = register_module("mlp", Mlp(dim, mlp_dim));
  if (norm_memory) norm_y = register_module("norm_y", MakeNorm(dim));
}

at::Tensor DecoderBlockImpl::forward(const at::Tensor& x_in, const at::Tensor& y,
                                     const RopeTables& xrope, const RopeTables& yrope) {
  at::Tensor x = x_in + attn(norm1(x_in), xrope);
  at::Tensor y_normed = norm_y ? norm_y(y) : y;
  x = x + cross_attn(norm2(x), y_normed, xrope, yrope);
  return x + mlp(norm3(x));
}

}  // namespace test3r::model
