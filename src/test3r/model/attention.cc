#include "test3r/model/attention.h"

#include <ATen/Parallel.h>
#include <immintrin.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "test3r/util/cpu.h"

namespace test3r::model {
namespace {

// Tile sizes. A micro tile is 6 rows x 16 columns: 12 accumulators of AVX2's 16 registers.
constexpr int64_t kMicroRows = 6;
constexpr int64_t kPanel = 16;      // K^T and V^T are packed in panels of 16 keys x head dim
constexpr int64_t kQueryTile = 48;  // query rows per task: 8 micro tiles share each key panel
constexpr int64_t kKeyBlock = 128;  // keys per online-softmax step (a multiple of kPanel)
constexpr double kLog2e = 1.4426950408889634;
constexpr float kMinExponent = -126.0f;  // below, 2^x is flushed to 2^-126 (negligible in a sum)

int64_t RoundUp(int64_t x, int64_t to) { return (x + to - 1) / to * to; }

// c[r, 0:width] (+)= sum_k a[r * lda + k] * b[k * ldb + 0:width] for r < rows (<= kMicroRows),
// width 8 or 16.
using MicroKernel = void (*)(int64_t depth, const float* a, int64_t lda, const float* b,
                             int64_t ldb, float* c, int64_t ldc, bool accumulate);

struct Kernels {
  MicroKernel micro[kMicroRows][2];  // [rows - 1][width / 8 - 1]
  // x[i] = 2^((x[i] - shift) * factor) for i < n; returns their sum. Subtracting before the
  // multiplication keeps the rounding relative to x - shift, which is small where it matters.
  float (*exp2_shifted)(float* x, int64_t n, float shift, float factor);
  float (*max_of)(const float* x, int64_t n);
};

// ---- portable kernels: plain loops the compiler vectorises ----

template <int kRows, int kWidth>
void MicroPortable(int64_t depth, const float* a, int64_t lda, const float* b, int64_t ldb,
                   float* c, int64_t ldc, bool accumulate) {
  float acc[kRows][kWidth];
  for (int r = 0; r < kRows; ++r) {
    for (int j = 0; j < kWidth; ++j) acc[r][j] = accumulate ? c[r * ldc + j] : 0.0f;
  }
  for (int64_t k = 0; k < depth; ++k) {
    const float* bk = b + k * ldb;
    for (int r = 0; r < kRows; ++r) {
      const float ar = a[r * lda + k];
      for (int j = 0; j < kWidth; ++j) acc[r][j] += ar * bk[j];
    }
  }
  for (int r = 0; r < kRows; ++r) {
    for (int j = 0; j < kWidth; ++j) c[r * ldc + j] = acc[r][j];
  }
}

// 2^x as 2^n * p(f), n = round(x), |f| <= 1/2, p the degree-7 Taylor polynomial of 2^f
// (truncation 5e-9 relative, below float rounding): within 1-2 ulp of exp2f.
constexpr float kExp2Poly[8] = {1.0f,
                                0.693147180559945f,
                                0.240226506959101f,
                                0.0555041086648216f,
                                0.00961812910762848f,
                                0.00133335581464284f,
                                0.000154035303933816f,
                                1.52527338040598e-05f};

float Exp2Portable(float x) {
  x = std::min(std::max(x, kMinExponent), 127.0f);
  const float n = std::nearbyint(x);
  const float f = x - n;
  float p = kExp2Poly[7];
  for (int i = 6; i >= 0; --i) p = p * f + kExp2Poly[i];
  return std::ldexp(p, static_cast<int>(n));
}

float Exp2ShiftedPortable(float* x, int64_t n, float shift, float factor) {
  float sum = 0.0f;
  for (int64_t i = 0; i < n; ++i) {
    x[i] = Exp2Portable((x[i] - shift) * factor);
    sum += x[i];
  }
  return sum;
}

float MaxOfPortable(const float* x, int64_t n) {
  float m = -std::numeric_limits<float>::infinity();
  for (int64_t i = 0; i < n; ++i) m = std::max(m, x[i]);
  return m;
}

const Kernels kPortableKernels = {{{MicroPortable<1, 8>, MicroPortable<1, 16>},
                                   {MicroPortable<2, 8>, MicroPortable<2, 16>},
                                   {MicroPortable<3, 8>, MicroPortable<3, 16>},
                                   {MicroPortable<4, 8>, MicroPortable<4, 16>},
                                   {MicroPortable<5, 8>, MicroPortable<5, 16>},
                                   {MicroPortable<6, 8>, MicroPortable<6, 16>}},
                                  Exp2ShiftedPortable,
                                  MaxOfPortable};

// ---- AVX2 + FMA kernels (chosen at run time) ----

template <int kRows, int kVectors>
__attribute__((target("avx2,fma"))) void MicroAvx2(int64_t depth, const float* a, int64_t lda,
                                                   const float* b, int64_t ldb, float* c,
                                                   int64_t ldc, bool accumulate) {
  __m256 acc[kRows][kVectors];
#pragma GCC unroll 6
  for (int r = 0; r < kRows; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < kVectors; ++v) {
      acc[r][v] = accumulate ? _mm256_loadu_ps(c + r * ldc + 8 * v) : _mm256_setzero_ps();
    }
  }
  for (int64_t k = 0; k < depth; ++k) {
    __m256 bk[kVectors];
#pragma GCC unroll 2
    for (int v = 0; v < kVectors; ++v) bk[v] = _mm256_loadu_ps(b + k * ldb + 8 * v);
#pragma GCC unroll 6
    for (int r = 0; r < kRows; ++r) {
      const __m256 ar = _mm256_broadcast_ss(a + r * lda + k);
#pragma GCC unroll 2
      for (int v = 0; v < kVectors; ++v) acc[r][v] = _mm256_fmadd_ps(ar, bk[v], acc[r][v]);
    }
  }
#pragma GCC unroll 6
  for (int r = 0; r < kRows; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < kVectors; ++v) _mm256_storeu_ps(c + r * ldc + 8 * v, acc[r][v]);
  }
}

__attribute__((target("avx2,fma"))) inline __m256 Exp2Avx2(__m256 x) {
  x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(kMinExponent)), _mm256_set1_ps(127.0f));
  const __m256 n = _mm256_round_ps(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  const __m256 f = _mm256_sub_ps(x, n);
  __m256 p = _mm256_set1_ps(kExp2Poly[7]);
  for (int i = 6; i >= 0; --i) p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(kExp2Poly[i]));
  const __m256i biased = _mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127));
  return _mm256_mul_ps(p, _mm256_castsi256_ps(_mm256_slli_epi32(biased, 23)));
}

__attribute__((target("avx2,fma"))) float HorizontalSum(__m256 x) {
  __m128 s = _mm_add_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps(x, 1));
  s = _mm_add_ps(s, _mm_movehl_ps(s, s));
  s = _mm_add_ss(s, _mm_shuffle_ps(s, s, 1));
  return _mm_cvtss_f32(s);
}

__attribute__((target("avx2,fma"))) float Exp2ShiftedAvx2(float* x, int64_t n, float shift,
                                                          float factor) {
  const __m256 shift8 = _mm256_set1_ps(shift), factor8 = _mm256_set1_ps(factor);
  __m256 sum8 = _mm256_setzero_ps();
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 e =
        Exp2Avx2(_mm256_mul_ps(_mm256_sub_ps(_mm256_loadu_ps(x + i), shift8), factor8));
    _mm256_storeu_ps(x + i, e);
    sum8 = _mm256_add_ps(sum8, e);
  }
  float sum = HorizontalSum(sum8);
  for (; i < n; ++i) {
    x[i] = Exp2Portable((x[i] - shift) * factor);
    sum += x[i];
  }
  return sum;
}

__attribute__((target("avx2,fma"))) float MaxOfAvx2(const float* x, int64_t n) {
  __m256 m8 = _mm256_set1_ps(-std::numeric_limits<float>::infinity());
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) m8 = _mm256_max_ps(m8, _mm256_loadu_ps(x + i));
  __m128 m = _mm_max_ps(_mm256_castps256_ps128(m8), _mm256_extractf128_ps(m8, 1));
  m = _mm_max_ps(m, _mm_movehl_ps(m, m));
  m = _mm_max_ss(m, _mm_shuffle_ps(m, m, 1));
  float out = _mm_cvtss_f32(m);
  for (; i < n; ++i) out = std::max(out, x[i]);
  return out;
}

const Kernels kAvx2Kernels = {{{MicroAvx2<1, 1>, MicroAvx2<1, 2>},
                               {MicroAvx2<2, 1>, MicroAvx2<2, 2>},
                               {MicroAvx2<3, 1>, MicroAvx2<3, 2>},
                               {MicroAvx2<4, 1>, MicroAvx2<4, 2>},
                               {MicroAvx2<5, 1>, MicroAvx2<5, 2>},
                               {MicroAvx2<6, 1>, MicroAvx2<6, 2>}},
                              Exp2ShiftedAvx2,
                              MaxOfAvx2};

const Kernels& KernelsFor(AttentionKernels which) {
  static const bool avx2 = HostCpu().avx2 && __builtin_cpu_supports("fma");
  return which == AttentionKernels::kBest && avx2 ? kAvx2Kernels : kPortableKernels;
}

// ---- tiles ----

// Where column block j0 (a multiple of kPanel) of a B operand starts: row-major B has
// panel_stride kPanel; B packed in panels of kPanel columns has panel_stride kPanel * depth.
struct Operand {
  const float* data;
  int64_t ld, panel_stride;
  const float* Columns(int64_t j0) const { return data + j0 / kPanel * panel_stride; }
};

// c[rows, width] (+)= a[rows, depth] b[depth, width], width a multiple of 8. Column panels
// outside, micro tiles of rows inside, so that one panel of b stays in L1 for the whole tile.
void TileMultiply(const Kernels& kern, int64_t rows, int64_t width, int64_t depth, const float* a,
                  int64_t lda, const Operand& b, float* c, int64_t ldc, bool accumulate) {
  for (int64_t j0 = 0; j0 < width; j0 += kPanel) {
    const int64_t vectors = std::min<int64_t>(kPanel, width - j0) / 8;
    const float* bj = b.Columns(j0);
    for (int64_t r0 = 0; r0 < rows; r0 += kMicroRows) {
      const int64_t micro_rows = std::min(kMicroRows, rows - r0);
      kern.micro[micro_rows - 1][vectors - 1](depth, a + r0 * lda, lda, bj, b.ld, c + r0 * ldc + j0,
                                              ldc, accumulate);
    }
  }
}

// dst[j, i] = src[i, j] for i < rows, j < cols.
void Transpose(const float* src, int64_t ld_src, int64_t rows, int64_t cols, float* dst,
               int64_t ld_dst) {
  for (int64_t i = 0; i < rows; ++i) {
    for (int64_t j = 0; j < cols; ++j) dst[j * ld_dst + i] = src[i * ld_src + j];
  }
}

// ---- operand packing (ATen ops, themselves parallel) ----

// [B, H, L, hd] -> float32 [B * H, L, padded_hd] contiguous, times `factor`.
at::Tensor PackRows(const at::Tensor& t, int64_t padded_hd, double factor = 1.0) {
  at::Tensor f = t.to(at::kFloat);
  if (factor != 1.0) f = f * factor;
  if (padded_hd != t.size(3)) f = at::constant_pad_nd(f, {0, padded_hd - t.size(3)});
  return f.reshape({t.size(0) * t.size(1), t.size(2), padded_hd}).contiguous();
}

// Packed rows [BH, L, hd] -> the transpose in panels: [BH, ceil(L / 16), hd, 16] (zero padded).
at::Tensor PackTransposedPanels(const at::Tensor& rows) {
  const int64_t bh = rows.size(0), length = rows.size(1), hd = rows.size(2);
  const int64_t padded = RoundUp(length, kPanel);
  at::Tensor p = padded == length ? rows : at::constant_pad_nd(rows, {0, 0, 0, padded - length});
  return p.view({bh, padded / kPanel, kPanel, hd}).permute({0, 1, 3, 2}).contiguous();
}

// Packed rows [BH, L, hd] -> column panels [BH, ceil(hd / 16), L, 16] (zero padded): each panel
// of a block of rows is contiguous, where rows of hd floats would spread over few cache sets.
at::Tensor PackColumnPanels(const at::Tensor& rows) {
  const int64_t bh = rows.size(0), length = rows.size(1), hd = rows.size(2);
  const int64_t padded = RoundUp(hd, kPanel);
  at::Tensor p = padded == hd ? rows : at::constant_pad_nd(rows, {0, padded - hd});
  return p.view({bh, length, padded / kPanel, kPanel}).permute({0, 2, 1, 3}).contiguous();
}

struct Shapes {
  int64_t batch, heads, queries, keys, hd, padded_hd;
};

Shapes ShapesOf(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v) {
  TORCH_CHECK(q.dim() == 4 && k.dim() == 4 && v.dim() == 4, "attention: 4-d q, k, v expected");
  TORCH_CHECK(k.sizes() == v.sizes(), "attention: k and v differ in shape");
  TORCH_CHECK(q.size(0) == k.size(0) && q.size(1) == k.size(1) && q.size(3) == k.size(3),
              "attention: q ", q.sizes(), " does not match k ", k.sizes());
  TORCH_CHECK(k.size(2) >= 1 && q.size(3) >= 1, "attention: no keys or empty head dim");
  return {q.size(0), q.size(1), q.size(2), k.size(2), q.size(3), RoundUp(q.size(3), 8)};
}

struct ForwardPass {
  at::Tensor out;  // [B, N, H, hd] in q's dtype: the blocks' [B, N, C] token layout
  // float32 [B * H, N, 2] per query row: the largest raw score q.k and the softmax denominator
  // sum 2^((q.k - max) scale log2e), from which backward recomputes the probabilities exactly.
  at::Tensor row_stats;
};

// The softmax takes 2^((s - max) * scale * log2e): the exponent's rounding error is relative to
// s - max, not to s (which for peaked scores is large).
ForwardPass Forward(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, double scale,
                    const Kernels& kern) {
  const Shapes s = ShapesOf(q, k, v);
  const int64_t bh_count = s.batch * s.heads, hdp = s.padded_hd;
  const at::Tensor qr = PackRows(q, hdp);
  const at::Tensor kt = PackTransposedPanels(PackRows(k, hdp));
  const at::Tensor vp = PackColumnPanels(PackRows(v, hdp));
  at::Tensor out = at::empty({s.batch, s.queries, s.heads, hdp}, q.options().dtype(at::kFloat));
  at::Tensor row_stats = at::empty({bh_count, s.queries, 2}, out.options());
  const float *q_data = qr.data_ptr<float>(), *kt_data = kt.data_ptr<float>(),
              *v_data = vp.data_ptr<float>();
  float *out_data = out.data_ptr<float>(), *stats_data = row_stats.data_ptr<float>();
  const float exponent_factor = static_cast<float>(scale * kLog2e);
  const int64_t tiles_per_head = (s.queries + kQueryTile - 1) / kQueryTile;
  const int64_t kt_head = RoundUp(s.keys, kPanel) * hdp;
  const int64_t v_head = RoundUp(hdp, kPanel) * s.keys;

  at::parallel_for(0, bh_count * tiles_per_head, 1, [&](int64_t begin, int64_t end) {
    std::vector<float> scores(kQueryTile * kKeyBlock), acc(kQueryTile * hdp);
    std::vector<float> row_max(kQueryTile), row_sum(kQueryTile);
    for (int64_t task = begin; task < end; ++task) {
      const int64_t bh = task / tiles_per_head, q0 = task % tiles_per_head * kQueryTile;
      const int64_t rows = std::min(kQueryTile, s.queries - q0);
      const float* q_tile = q_data + (bh * s.queries + q0) * hdp;
      std::fill(acc.begin(), acc.end(), 0.0f);
      std::fill(row_max.begin(), row_max.end(), -std::numeric_limits<float>::infinity());
      std::fill(row_sum.begin(), row_sum.end(), 0.0f);
      for (int64_t j0 = 0; j0 < s.keys; j0 += kKeyBlock) {
        const int64_t cols = std::min(kKeyBlock, s.keys - j0);
        const Operand k_block{kt_data + bh * kt_head + j0 * hdp, kPanel, kPanel * hdp};
        TileMultiply(kern, rows, RoundUp(cols, kPanel), hdp, q_tile, hdp, k_block, scores.data(),
                     kKeyBlock, false);
        for (int64_t r = 0; r < rows; ++r) {
          float* p = scores.data() + r * kKeyBlock;
          const float new_max = std::max(row_max[r], kern.max_of(p, cols));
          // 0 on the first block (the running max starts at -inf).
          const float rescale = std::exp2((row_max[r] - new_max) * exponent_factor);
          row_sum[r] = row_sum[r] * rescale + kern.exp2_shifted(p, cols, new_max, exponent_factor);
          row_max[r] = new_max;
          if (rescale != 1.0f) {
            float* o = acc.data() + r * hdp;
            for (int64_t d = 0; d < hdp; ++d) o[d] *= rescale;
          }
        }
        const Operand v_block{v_data + bh * v_head + j0 * kPanel, kPanel, kPanel * s.keys};
        TileMultiply(kern, rows, hdp, cols, scores.data(), kKeyBlock, v_block, acc.data(), hdp,
                     true);
      }
      const int64_t b = bh / s.heads, h = bh % s.heads;
      for (int64_t r = 0; r < rows; ++r) {
        const float inv = 1.0f / row_sum[r];
        float* o = out_data + ((b * s.queries + q0 + r) * s.heads + h) * hdp;
        for (int64_t d = 0; d < hdp; ++d) o[d] = acc[r * hdp + d] * inv;
        float* stats = stats_data + 2 * (bh * s.queries + q0 + r);
        stats[0] = row_max[r];
        stats[1] = row_sum[r];
      }
    }
  });
  if (hdp != s.hd) out = out.narrow(3, 0, s.hd);
  return {out.to(q.scalar_type()), row_stats};
}

struct Gradients {
  at::Tensor dq, dk, dv;
};

// FlashAttention-2's backward per head: P recomputed from the forward's row statistics,
// dV += P^T dO, dP = dO V^T, dS = P (dP - D) with D = rowsum(dO * O), dQ = dS K scale,
// dK += dS^T Q scale.
Gradients Backward(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                   const at::Tensor& out, const at::Tensor& row_stats, const at::Tensor& dout,
                   double scale, const Kernels& kern) {
  const Shapes s = ShapesOf(q, k, v);
  const int64_t bh_count = s.batch * s.heads, hdp = s.padded_hd;
  const at::Tensor qr = PackRows(q, hdp);
  const at::Tensor kr = PackRows(k, hdp), vr = PackRows(v, hdp);
  const at::Tensor kt = PackTransposedPanels(kr), vt = PackTransposedPanels(vr);
  const at::Tensor dor = PackRows(dout, hdp);
  const at::Tensor dsum = (dout.to(at::kFloat) * out.to(at::kFloat))
                              .sum(-1)
                              .reshape({bh_count, s.queries})
                              .contiguous();
  const auto float_opts = q.options().dtype(at::kFloat);
  at::Tensor dq = at::empty({bh_count, s.queries, hdp}, float_opts);
  at::Tensor dk = at::empty({bh_count, s.keys, hdp}, float_opts);
  at::Tensor dv = at::empty({bh_count, s.keys, hdp}, float_opts);
  const float *q_data = qr.data_ptr<float>(), *k_data = kr.data_ptr<float>(),
              *kt_data = kt.data_ptr<float>(), *vt_data = vt.data_ptr<float>(),
              *do_data = dor.data_ptr<float>(), *stats_data = row_stats.data_ptr<float>(),
              *dsum_data = dsum.data_ptr<float>();
  float *dq_data = dq.data_ptr<float>(), *dk_data = dk.data_ptr<float>(),
        *dv_data = dv.data_ptr<float>();
  const int64_t panels_head = RoundUp(s.keys, kPanel) * hdp;
  const float exponent_factor = static_cast<float>(scale * kLog2e);
  const float grad_factor = static_cast<float>(scale);

  // One task per head: its dK and dV sum over all query tiles without sharing.
  at::parallel_for(0, bh_count, 1, [&](int64_t begin, int64_t end) {
    std::vector<float> probs(kQueryTile * kKeyBlock), dprobs(kQueryTile * kKeyBlock);
    std::vector<float> transposed(kKeyBlock * kQueryTile), dq_tile(kQueryTile * hdp);
    for (int64_t bh = begin; bh < end; ++bh) {
      float* dk_head = dk_data + bh * s.keys * hdp;
      float* dv_head = dv_data + bh * s.keys * hdp;
      std::fill(dk_head, dk_head + s.keys * hdp, 0.0f);
      std::fill(dv_head, dv_head + s.keys * hdp, 0.0f);
      for (int64_t q0 = 0; q0 < s.queries; q0 += kQueryTile) {
        const int64_t rows = std::min(kQueryTile, s.queries - q0);
        const float* q_tile = q_data + (bh * s.queries + q0) * hdp;
        const float* do_tile = do_data + (bh * s.queries + q0) * hdp;
        const float* stats = stats_data + 2 * (bh * s.queries + q0);
        const float* row_dsum = dsum_data + bh * s.queries + q0;
        std::fill(dq_tile.begin(), dq_tile.end(), 0.0f);
        for (int64_t j0 = 0; j0 < s.keys; j0 += kKeyBlock) {
          const int64_t cols = std::min(kKeyBlock, s.keys - j0), width = RoundUp(cols, kPanel);
          const Operand k_panels{kt_data + bh * panels_head + j0 * hdp, kPanel, kPanel * hdp};
          const Operand v_panels{vt_data + bh * panels_head + j0 * hdp, kPanel, kPanel * hdp};
          TileMultiply(kern, rows, width, hdp, q_tile, hdp, k_panels, probs.data(), kKeyBlock,
                       false);
          for (int64_t r = 0; r < rows; ++r) {
            float* p = probs.data() + r * kKeyBlock;
            kern.exp2_shifted(p, cols, stats[2 * r], exponent_factor);
            const float inv_sum = 1.0f / stats[2 * r + 1];
            for (int64_t j = 0; j < cols; ++j) p[j] *= inv_sum;
          }
          Transpose(probs.data(), kKeyBlock, rows, cols, transposed.data(), kQueryTile);
          TileMultiply(kern, cols, hdp, rows, transposed.data(), kQueryTile, {do_tile, hdp, kPanel},
                       dv_head + j0 * hdp, hdp, true);
          TileMultiply(kern, rows, width, hdp, do_tile, hdp, v_panels, dprobs.data(), kKeyBlock,
                       false);
          for (int64_t r = 0; r < rows; ++r) {
            float* p = probs.data() + r * kKeyBlock;  // becomes dS
            const float* dp = dprobs.data() + r * kKeyBlock;
            for (int64_t j = 0; j < cols; ++j) p[j] *= dp[j] - row_dsum[r];
          }
          TileMultiply(kern, rows, hdp, cols, probs.data(), kKeyBlock,
                       {k_data + (bh * s.keys + j0) * hdp, hdp, kPanel}, dq_tile.data(), hdp, true);
          Transpose(probs.data(), kKeyBlock, rows, cols, transposed.data(), kQueryTile);
          TileMultiply(kern, cols, hdp, rows, transposed.data(), kQueryTile, {q_tile, hdp, kPanel},
                       dk_head + j0 * hdp, hdp, true);
        }
        float* dq_rows = dq_data + (bh * s.queries + q0) * hdp;
        for (int64_t i = 0; i < rows * hdp; ++i) dq_rows[i] = dq_tile[i] * grad_factor;
      }
      for (int64_t i = 0; i < s.keys * hdp; ++i) dk_head[i] *= grad_factor;
    }
  });
  auto unpack = [&](at::Tensor g, const at::Tensor& like) {
    g = g.view({s.batch, s.heads, like.size(2), hdp});
    if (hdp != s.hd) g = g.narrow(3, 0, s.hd);
    return g.to(like.scalar_type());
  };
  return {unpack(dq, q), unpack(dk, k), unpack(dv, v)};
}

struct FusedAttentionFunction : torch::autograd::Function<FusedAttentionFunction> {
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& q,
                            const at::Tensor& k, const at::Tensor& v, double scale,
                            int64_t kernels) {
    const Kernels& kern = KernelsFor(static_cast<AttentionKernels>(kernels));
    ForwardPass pass = Forward(q, k, v, scale, kern);
    at::Tensor out = pass.out.permute({0, 2, 1, 3});
    ctx->save_for_backward({q, k, v, out});
    ctx->saved_data["row_stats"] = pass.row_stats;
    ctx->saved_data["scale"] = scale;
    ctx->saved_data["kernels"] = kernels;
    return out;
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_out) {
    const auto saved = ctx->get_saved_variables();
    const Kernels& kern =
        KernelsFor(static_cast<AttentionKernels>(ctx->saved_data["kernels"].toInt()));
    Gradients g =
        Backward(saved[0], saved[1], saved[2], saved[3], ctx->saved_data["row_stats"].toTensor(),
                 grad_out[0], ctx->saved_data["scale"].toDouble(), kern);
    return {g.dq, g.dk, g.dv, at::Tensor(), at::Tensor()};
  }
};

}  // namespace

bool FusedAttentionSupports(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v) {
  const auto dtype = q.scalar_type();
  return q.is_cpu() && k.is_cpu() && v.is_cpu() && q.dim() == 4 && k.dim() == 4 && v.dim() == 4 &&
         (dtype == at::kFloat || dtype == at::kBFloat16) && k.scalar_type() == dtype &&
         v.scalar_type() == dtype;
}

FusedAttentionResult FusedAttentionForward(const at::Tensor& q, const at::Tensor& k,
                                           const at::Tensor& v, double scale,
                                           AttentionKernels kernels) {
  at::NoGradGuard no_grad;
  ForwardPass pass = Forward(q, k, v, scale, KernelsFor(kernels));
  // logsumexp = max * scale + ln(sum).
  const at::Tensor stats = pass.row_stats.view({q.size(0), q.size(1), q.size(2), 2});
  return {pass.out.permute({0, 2, 1, 3}), stats.select(3, 0) * scale + stats.select(3, 1).log()};
}

at::Tensor FusedAttention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                          double scale, AttentionKernels kernels) {
  TORCH_CHECK(FusedAttentionSupports(q, k, v),
              "FusedAttention: CPU float32 or bf16 4-d tensors of one dtype expected");
  const bool graph =
      at::GradMode::is_enabled() && (q.requires_grad() || k.requires_grad() || v.requires_grad());
  if (graph) return FusedAttentionFunction::apply(q, k, v, scale, static_cast<int64_t>(kernels));
  return FusedAttentionForward(q, k, v, scale, kernels).out;
}

}  // namespace test3r::model
