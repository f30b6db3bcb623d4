#include "test3r/align/alignment_loss.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <array>
#include <cmath>
#include <utility>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

#include "test3r/util/error.h"

namespace test3r::align {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

constexpr int64_t kPixelsPerTask = 2048;

// Loss and gradients of one side (i or j) of every edge, accumulated over a pixel range.
// Per-task sums are in double so that the result does not depend on the split into tasks.
struct SideSums {
  double loss = 0;
  std::vector<std::array<double, 12>> edge_grad;  // dR (9, row-major) and dt (3) per edge
};

// Pixels are taken kLanes at a time into float partial sums (independent lanes, so the compiler
// vectorises them), which go to the double sums every kFlushPixels pixels.
constexpr int kLanes = 8;
constexpr int64_t kFlushPixels = 256;

// One edge over `count` pixels: p [count, 3] and w [count] its predictions and weights, X and gX
// the world points (and their gradient) of the same pixels; adds the weighted sum of distances
// to *loss and its gradient in R and t to g.
template <bool kL1, bool kGrad>
__attribute__((target_clones("avx2", "default"))) void AccumulateEdgeOf(
    const float* __restrict p, const float* __restrict w, const float* __restrict X,
    float* __restrict gX, const float* R_in, const float* t_in, float fscale, int64_t count,
    double* loss_out, double* g) {
  float R[9], t[3];
  for (int c = 0; c < 9; ++c) R[c] = R_in[c];
  for (int c = 0; c < 3; ++c) t[c] = t_in[c];
  double loss = 0;
  for (int64_t a0 = 0; a0 < count; a0 += kFlushPixels) {
    const int64_t a1 = std::min(count, a0 + kFlushPixels);
    float lane_loss[kLanes] = {}, lane_g[12][kLanes] = {};
    // One pixel into lane l of the partial sums.
    auto pixel = [&](int64_t a, int l) {
      const float px = p[3 * a], py = p[3 * a + 1], pz = p[3 * a + 2];
      const float d0 = X[3 * a] - (R[0] * px + R[1] * py + R[2] * pz + t[0]);
      const float d1 = X[3 * a + 1] - (R[3] * px + R[4] * py + R[5] * pz + t[1]);
      const float d2 = X[3 * a + 2] - (R[6] * px + R[7] * py + R[8] * pz + t[2]);
      const float sq = d0 * d0 + d1 * d1 + d2 * d2;
      float k;  // d(w * dist) / d(d), per unit of d
      if constexpr (kL1) {
        const float dist = std::sqrt(sq);
        lane_loss[l] += w[a] * dist;
        k = dist > 0 ? w[a] / dist : 0.0f;  // as autograd's norm backward at 0
      } else {
        lane_loss[l] += w[a] * sq;
        k = 2 * w[a];
      }
      if constexpr (kGrad) {
        const float ks = k * fscale, k0 = ks * d0, k1 = ks * d1, k2 = ks * d2;
        gX[3 * a] += k0;
        gX[3 * a + 1] += k1;
        gX[3 * a + 2] += k2;
        // d(aligned)/dR = -k d pred^T, d/dt = -k d
        lane_g[0][l] -= k0 * px, lane_g[1][l] -= k0 * py, lane_g[2][l] -= k0 * pz;
        lane_g[3][l] -= k1 * px, lane_g[4][l] -= k1 * py, lane_g[5][l] -= k1 * pz;
        lane_g[6][l] -= k2 * px, lane_g[7][l] -= k2 * py, lane_g[8][l] -= k2 * pz;
        lane_g[9][l] -= k0, lane_g[10][l] -= k1, lane_g[11][l] -= k2;
      }
    };
    int64_t a = a0;
    for (; a + kLanes <= a1; a += kLanes)
      for (int l = 0; l < kLanes; ++l) pixel(a + l, l);
    for (int l = 0; a < a1; ++a, ++l) pixel(a, l);
    for (int l = 0; l < kLanes; ++l) {
      loss += lane_loss[l];
      for (int c = 0; c < 12; ++c) g[c] += lane_g[c][l];
    }
  }
  *loss_out = loss;
}

// float16 -> float32, F16C where the CPU has it.
#if defined(__x86_64__) || defined(__i386__)
__attribute__((target("avx,f16c"))) void HalfToFloatF16c(const c10::Half* src, float* dst,
                                                         int64_t n) {
  int64_t k = 0;
  for (; k + 8 <= n; k += 8) {
    const __m128i h = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + k));
    _mm256_storeu_ps(dst + k, _mm256_cvtph_ps(h));
  }
  for (; k < n; ++k) dst[k] = static_cast<float>(src[k]);
}
#endif

void HalfToFloat(const c10::Half* src, float* dst, int64_t n) {
#if defined(__x86_64__) || defined(__i386__)
  static const bool f16c = __builtin_cpu_supports("f16c");
  if (f16c) return HalfToFloatF16c(src, dst, n);
#endif
  for (int64_t k = 0; k < n; ++k) dst[k] = static_cast<float>(src[k]);
}

// Pixels [begin, end) of `t` (float32 or float16, `width` values per pixel) as float32: a
// pointer into t, or into `buffer` after conversion.
const float* FloatChunk(const at::Tensor& t, int64_t width, int64_t begin, int64_t end,
                        std::vector<float>* buffer) {
  if (t.scalar_type() == at::kFloat) return t.data_ptr<float>() + begin * width;
  buffer->resize(static_cast<size_t>((end - begin) * width));
  HalfToFloat(t.data_ptr<c10::Half>() + begin * width, buffer->data(), (end - begin) * width);
  return buffer->data();
}

void AccumulateSide(const std::vector<at::Tensor>& pred, const std::vector<at::Tensor>& weight,
                    const int64_t* image, int64_t A, const float* world, float* world_grad,
                    const float* rot, const float* trans, double scale, bool l1, int64_t begin,
                    int64_t end, SideSums* sums) {
  auto* accumulate =
      l1 ? (world_grad ? AccumulateEdgeOf<true, true> : AccumulateEdgeOf<true, false>)
         : (world_grad ? AccumulateEdgeOf<false, true> : AccumulateEdgeOf<false, false>);
  std::vector<float> pred_buffer, weight_buffer;
  const int64_t E = static_cast<int64_t>(pred.size());
  const float fscale = static_cast<float>(scale);
  for (int64_t e = 0; e < E; ++e) {
    // Pixels beyond the edge's own area are padding of weight 0: they add nothing.
    const int64_t stop = std::min(end, weight[e].numel());
    if (stop <= begin) continue;
    const float* p = FloatChunk(pred[e], 3, begin, stop, &pred_buffer);
    const float* w = FloatChunk(weight[e], 1, begin, stop, &weight_buffer);
    const int64_t offset = (image[e] * A + begin) * 3;
    double loss = 0;
    double g[12] = {0};
    accumulate(p, w, world + offset, world_grad ? world_grad + offset : nullptr, rot + 9 * e,
               trans + 3 * e, fscale, stop - begin, &loss, g);
    sums->loss += loss * scale;
    if (world_grad)
      for (int c = 0; c < 12; ++c) sums->edge_grad[e][c] += g[c];
  }
}

struct FusedPairwise : torch::autograd::Function<FusedPairwise> {
  static variable_list forward(AutogradContext* ctx, const at::Tensor& world_in,
                               const at::Tensor& rot_in, const at::Tensor& trans_in,
                               const PairwiseTerm* term) {
    const at::Tensor world = world_in.contiguous(), rot = rot_in.contiguous(),
                     trans = trans_in.contiguous();
    const bool grad =
        world_in.requires_grad() || rot_in.requires_grad() || trans_in.requires_grad();
    const int64_t E = rot.size(0), A = world.size(1);
    at::Tensor world_grad = grad ? torch::zeros_like(world) : at::Tensor();
    const int64_t tasks = (A + kPixelsPerTask - 1) / kPixelsPerTask;
    std::vector<SideSums> sums(tasks);
    for (auto& s : sums) s.edge_grad.assign(E, {});
    const at::Tensor ei = term->ei.contiguous(), ej = term->ej.contiguous();
    at::parallel_for(0, tasks, 1, [&](int64_t t0, int64_t t1) {
      for (int64_t t = t0; t < t1; ++t) {
        const int64_t begin = t * kPixelsPerTask, end = std::min(A, begin + kPixelsPerTask);
        float* gX = grad ? world_grad.data_ptr<float>() : nullptr;
        // Tasks own disjoint pixel ranges, so their writes to world_grad never overlap.
        AccumulateSide(term->pred_i, term->weight_i, ei.data_ptr<int64_t>(), A,
                       world.data_ptr<float>(), gX, rot.data_ptr<float>(), trans.data_ptr<float>(),
                       1.0 / term->area_i, term->l1, begin, end, &sums[t]);
        AccumulateSide(term->pred_j, term->weight_j, ej.data_ptr<int64_t>(), A,
                       world.data_ptr<float>(), gX, rot.data_ptr<float>(), trans.data_ptr<float>(),
                       1.0 / term->area_j, term->l1, begin, end, &sums[t]);
      }
    });
    double loss = 0;
    std::vector<double> edge(E * 12, 0.0);
    for (const SideSums& s : sums) {  // in task order: independent of the thread count
      loss += s.loss;
      for (int64_t e = 0; e < E; ++e)
        for (int c = 0; c < 12; ++c) edge[e * 12 + c] += s.edge_grad[e][c];
    }
    if (grad) {
      at::Tensor g = torch::from_blob(edge.data(), {E, 12}, torch::kFloat64).to(torch::kFloat32);
      ctx->saved_data["world"] = world_grad;
      ctx->saved_data["rot"] = g.narrow(1, 0, 9).reshape({E, 3, 3});
      ctx->saved_data["trans"] = g.narrow(1, 9, 3).contiguous();
    }
    return {torch::tensor(static_cast<float>(loss), world.options())};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    const at::Tensor go = grad_out[0];
    return {ctx->saved_data["world"].toTensor() * go, ctx->saved_data["rot"].toTensor() * go,
            ctx->saved_data["trans"].toTensor() * go, at::Tensor()};
  }
};

}  // namespace

bool FusedPairwiseLossAvailable(const at::Tensor& world) {
  return world.device().is_cpu() && world.scalar_type() == at::kFloat;
}

at::Tensor FusedPairwiseLoss(const at::Tensor& world, const at::Tensor& rot,
                             const at::Tensor& trans, const PairwiseTerm& term) {
  const size_t E = static_cast<size_t>(rot.size(0));
  for (const auto* list : {&term.pred_i, &term.pred_j, &term.weight_i, &term.weight_j}) {
    if (list->size() != E) Fail("FusedPairwiseLoss: ", list->size(), " tensors for ", E, " edges");
    for (const at::Tensor& t : *list)
      if (!t.is_contiguous() || !t.device().is_cpu() ||
          (t.scalar_type() != at::kFloat && t.scalar_type() != at::kHalf))
        Fail(
            "FusedPairwiseLoss: predictions and weights must be contiguous float32 or float16 "
            "on the CPU");
  }
  for (size_t e = 0; e < E; ++e)
    for (const auto& [pred, weight] : {std::pair{&term.pred_i[e], &term.weight_i[e]},
                                       std::pair{&term.pred_j[e], &term.weight_j[e]}})
      if (pred->numel() != 3 * weight->numel() || weight->numel() > world.size(1))
        Fail("FusedPairwiseLoss: edge ", e, " has ", pred->numel(), " point values for ",
             weight->numel(), " weights (at most ", world.size(1), " pixels)");
  return FusedPairwise::apply(world, rot, trans, &term)[0];
}

}  // namespace test3r::align
