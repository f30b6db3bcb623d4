#include "test3r/align/alignment_loss.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <array>
#include <cmath>
#include <vector>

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

void AccumulateSide(const float* pred, const float* weight, const int64_t* image, int64_t E,
                    int64_t A, const float* world, float* world_grad, const float* rot,
                    const float* trans, double scale, bool l1, int64_t begin, int64_t end,
                    SideSums* sums) {
  for (int64_t e = 0; e < E; ++e) {
    const float* R = rot + 9 * e;
    const float* t = trans + 3 * e;
    const float* X = world + image[e] * A * 3;
    float* gX = world_grad ? world_grad + image[e] * A * 3 : nullptr;
    const float* p = pred + e * A * 3;
    const float* w = weight + e * A;
    double loss = 0;
    double g[12] = {0};
    for (int64_t a = begin; a < end; ++a) {
      const float px = p[3 * a], py = p[3 * a + 1], pz = p[3 * a + 2];
      const float d0 = X[3 * a] - (R[0] * px + R[1] * py + R[2] * pz + t[0]);
      const float d1 = X[3 * a + 1] - (R[3] * px + R[4] * py + R[5] * pz + t[1]);
      const float d2 = X[3 * a + 2] - (R[6] * px + R[7] * py + R[8] * pz + t[2]);
      const float sq = d0 * d0 + d1 * d1 + d2 * d2;
      float k;  // d(w * dist) / d(d), per unit of d
      if (l1) {
        const float dist = std::sqrt(sq);
        loss += static_cast<double>(w[a]) * dist;
        k = dist > 0 ? w[a] / dist : 0.0f;  // as autograd's norm backward at 0
      } else {
        loss += static_cast<double>(w[a]) * sq;
        k = 2 * w[a];
      }
      if (!gX) continue;
      const float k0 = static_cast<float>(k * scale) * d0, k1 = static_cast<float>(k * scale) * d1,
                  k2 = static_cast<float>(k * scale) * d2;
      gX[3 * a] += k0;
      gX[3 * a + 1] += k1;
      gX[3 * a + 2] += k2;
      // d(aligned)/dR = -k d pred^T, d/dt = -k d
      g[0] -= k0 * px, g[1] -= k0 * py, g[2] -= k0 * pz;
      g[3] -= k1 * px, g[4] -= k1 * py, g[5] -= k1 * pz;
      g[6] -= k2 * px, g[7] -= k2 * py, g[8] -= k2 * pz;
      g[9] -= k0, g[10] -= k1, g[11] -= k2;
    }
    sums->loss += loss * scale;
    if (gX)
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
        AccumulateSide(term->pred_i.data_ptr<float>(), term->weight_i.data_ptr<float>(),
                       ei.data_ptr<int64_t>(), E, A, world.data_ptr<float>(), gX,
                       rot.data_ptr<float>(), trans.data_ptr<float>(), 1.0 / term->area_i, term->l1,
                       begin, end, &sums[t]);
        AccumulateSide(term->pred_j.data_ptr<float>(), term->weight_j.data_ptr<float>(),
                       ej.data_ptr<int64_t>(), E, A, world.data_ptr<float>(), gX,
                       rot.data_ptr<float>(), trans.data_ptr<float>(), 1.0 / term->area_j, term->l1,
                       begin, end, &sums[t]);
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
  for (const at::Tensor* t : {&term.pred_i, &term.pred_j, &term.weight_i, &term.weight_j}) {
    if (!t->is_contiguous() || t->scalar_type() != at::kFloat || !t->device().is_cpu())
      Fail("FusedPairwiseLoss: predictions and weights must be contiguous float32 on the CPU");
  }
  return FusedPairwise::apply(world, rot, trans, &term)[0];
}

}  // namespace test3r::align
