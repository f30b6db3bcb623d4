#include "test3r/align/alignment_loss.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace test3r::align {
namespace {

// The same sum written with autograd ops, as GlobalAligner does without the kernel.
at::Tensor Reference(const at::Tensor& world, const at::Tensor& rot, const at::Tensor& trans,
                     const PairwiseTerm& t) {
  const at::Tensor rot_t = rot.transpose(1, 2);
  const at::Tensor di =
      world.index_select(0, t.ei) - (torch::matmul(t.pred_i, rot_t) + trans.unsqueeze(1));
  const at::Tensor dj =
      world.index_select(0, t.ej) - (torch::matmul(t.pred_j, rot_t) + trans.unsqueeze(1));
  const at::Tensor li = t.l1 ? di.norm(2, -1) : di.square().sum(-1);
  const at::Tensor lj = t.l1 ? dj.norm(2, -1) : dj.square().sum(-1);
  return (li * t.weight_i).sum() / t.area_i + (lj * t.weight_j).sum() / t.area_j;
}

void ExpectClose(const at::Tensor& a, const at::Tensor& b, double rel, const char* what) {
  const double scale = b.abs().max().item<double>();
  EXPECT_LE((a - b).abs().max().item<double>(), rel * scale) << what;
}

TEST(FusedPairwiseLoss, MatchesAutogradForBothDistances) {
  torch::manual_seed(3);
  const int64_t n = 4, E = 7, A = 5000;  // A spans several pixel tasks
  PairwiseTerm term;
  term.pred_i = torch::randn({E, A, 3});
  term.pred_j = torch::randn({E, A, 3});
  term.weight_i = torch::rand({E, A});
  term.weight_j = torch::rand({E, A});
  term.ei = torch::tensor({0, 1, 2, 3, 0, 1, 2}, torch::kLong);
  term.ej = torch::tensor({1, 2, 3, 0, 2, 3, 3}, torch::kLong);
  term.area_i = 1234.0;
  term.area_j = 987.0;
  at::Tensor world_data = torch::randn({n, A, 3});
  // One pixel whose aligned prediction lands exactly on the world point (distance 0).
  world_data[0][0] = term.pred_i[0][0].clone();
  for (bool l1 : {true, false}) {
    term.l1 = l1;
    const at::Tensor world = world_data.clone().requires_grad_(true);
    const at::Tensor rot = torch::eye(3).repeat({E, 1, 1}).requires_grad_(true);
    const at::Tensor trans = torch::zeros({E, 3}).requires_grad_(true);
    const at::Tensor rot2 = (rot.detach() * 1.3 + 0.1 * torch::randn({E, 3, 3})).requires_grad_();
    const at::Tensor trans2 = torch::randn({E, 3}).requires_grad_();
    for (int moved = 0; moved < 2; ++moved) {
      const at::Tensor R = moved ? rot2 : rot, t = moved ? trans2 : trans;
      const at::Tensor expected = Reference(world, R, t, term);
      const auto eg = torch::autograd::grad({expected}, {world, R, t});
      const at::Tensor fused = FusedPairwiseLoss(world, R, t, term);
      const auto fg = torch::autograd::grad({fused * 2}, {world, R, t});
      EXPECT_NEAR(fused.item<double>() / expected.item<double>(), 1.0, 1e-5) << l1;
      ExpectClose(fg[0], 2 * eg[0], 1e-5, "world");
      ExpectClose(fg[1], 2 * eg[1], 1e-4, "rot");
      ExpectClose(fg[2], 2 * eg[2], 1e-4, "trans");
    }
  }
}

TEST(FusedPairwiseLoss, SameResultForAnyThreadCount) {
  torch::manual_seed(5);
  PairwiseTerm term;
  term.pred_i = torch::randn({3, 9000, 3});
  term.pred_j = torch::randn({3, 9000, 3});
  term.weight_i = torch::rand({3, 9000});
  term.weight_j = torch::rand({3, 9000});
  term.ei = torch::tensor({0, 1, 2}, torch::kLong);
  term.ej = torch::tensor({1, 2, 0}, torch::kLong);
  const at::Tensor world = torch::randn({3, 9000, 3});
  const at::Tensor rot = torch::eye(3).repeat({3, 1, 1}), trans = torch::zeros({3, 3});
  const int threads = at::get_num_threads();
  at::set_num_threads(1);
  const double one = FusedPairwiseLoss(world, rot, trans, term).item<double>();
  at::set_num_threads(2);
  const double two = FusedPairwiseLoss(world, rot, trans, term).item<double>();
  at::set_num_threads(threads);
  EXPECT_EQ(one, two);
}

}  // namespace
}  // namespace test3r::align
