#include "test3r/align/alignment_loss.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace test3r::align {
namespace {

// Stacked [E, A, 3] predictions and [E, A] weights, as the kernel's per-edge lists.
struct Stacks {
  at::Tensor pred_i, pred_j, weight_i, weight_j;
  void Into(PairwiseTerm* t) const {
    t->pred_i = pred_i.unbind(0);
    t->pred_j = pred_j.unbind(0);
    t->weight_i = weight_i.unbind(0);
    t->weight_j = weight_j.unbind(0);
  }
};

// The same sum written with autograd ops, as GlobalAligner does without the kernel.
at::Tensor Reference(const at::Tensor& world, const at::Tensor& rot, const at::Tensor& trans,
                     const Stacks& s, const PairwiseTerm& t) {
  const at::Tensor rot_t = rot.transpose(1, 2);
  const at::Tensor di =
      world.index_select(0, t.ei) - (torch::matmul(s.pred_i, rot_t) + trans.unsqueeze(1));
  const at::Tensor dj =
      world.index_select(0, t.ej) - (torch::matmul(s.pred_j, rot_t) + trans.unsqueeze(1));
  const at::Tensor li = t.l1 ? di.norm(2, -1) : di.square().sum(-1);
  const at::Tensor lj = t.l1 ? dj.norm(2, -1) : dj.square().sum(-1);
  return (li * s.weight_i).sum() / t.area_i + (lj * s.weight_j).sum() / t.area_j;
}

void ExpectClose(const at::Tensor& a, const at::Tensor& b, double rel, const char* what) {
  const double scale = b.abs().max().item<double>();
  EXPECT_LE((a - b).abs().max().item<double>(), rel * scale) << what;
}

TEST(FusedPairwiseLoss, MatchesAutogradForBothDistances) {
  torch::manual_seed(3);
  const int64_t n = 4, E = 7, A = 5000;  // A spans several pixel tasks
  PairwiseTerm term;
  const Stacks s{torch::randn({E, A, 3}), torch::randn({E, A, 3}), torch::rand({E, A}),
                 torch::rand({E, A})};
  s.Into(&term);
  term.ei = torch::tensor({0, 1, 2, 3, 0, 1, 2}, torch::kLong);
  term.ej = torch::tensor({1, 2, 3, 0, 2, 3, 3}, torch::kLong);
  term.area_i = 1234.0;
  term.area_j = 987.0;
  at::Tensor world_data = torch::randn({n, A, 3});
  // One pixel whose aligned prediction lands exactly on the world point (distance 0).
  world_data[0][0] = s.pred_i[0][0].clone();
  for (bool l1 : {true, false}) {
    term.l1 = l1;
    const at::Tensor world = world_data.clone().requires_grad_(true);
    const at::Tensor rot = torch::eye(3).repeat({E, 1, 1}).requires_grad_(true);
    const at::Tensor trans = torch::zeros({E, 3}).requires_grad_(true);
    const at::Tensor rot2 = (rot.detach() * 1.3 + 0.1 * torch::randn({E, 3, 3})).requires_grad_();
    const at::Tensor trans2 = torch::randn({E, 3}).requires_grad_();
    for (int moved = 0; moved < 2; ++moved) {
      const at::Tensor R = moved ? rot2 : rot, t = moved ? trans2 : trans;
      const at::Tensor expected = Reference(world, R, t, s, term);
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
  Stacks{torch::randn({3, 9000, 3}), torch::randn({3, 9000, 3}), torch::rand({3, 9000}),
         torch::rand({3, 9000})}
      .Into(&term);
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

// The compact store: float16 predictions and weights (converted a chunk at a time) give the sum
// of their float32 values, and edges smaller than the largest image count only their own pixels.
TEST(FusedPairwiseLoss, Float16InputsAndUnpaddedEdgesMatchFloat32) {
  torch::manual_seed(7);
  const int64_t n = 3, E = 4, A = 5000;
  const std::vector<int64_t> areas = {A, 4321, A, 17};
  PairwiseTerm half, full;
  for (int64_t e = 0; e < E; ++e) {
    for (int side = 0; side < 2; ++side) {
      const at::Tensor p = torch::randn({areas[e], 3}).to(torch::kHalf);
      const at::Tensor w = torch::rand({areas[e]}).to(torch::kHalf);
      (side ? half.pred_j : half.pred_i).push_back(p);
      (side ? half.weight_j : half.weight_i).push_back(w);
      // The float32 reference: the same values, zero padded to A.
      (side ? full.pred_j : full.pred_i)
          .push_back(torch::cat({p.to(torch::kFloat), torch::zeros({A - areas[e], 3})}));
      (side ? full.weight_j : full.weight_i)
          .push_back(torch::cat({w.to(torch::kFloat), torch::zeros({A - areas[e]})}));
    }
  }
  for (PairwiseTerm* t : {&half, &full}) {
    t->ei = torch::tensor({0, 1, 2, 0}, torch::kLong);
    t->ej = torch::tensor({1, 2, 0, 2}, torch::kLong);
    t->area_i = 900.0;
    t->area_j = 800.0;
  }
  const at::Tensor world0 = torch::randn({n, A, 3});
  const at::Tensor rot0 = torch::eye(3).repeat({E, 1, 1}) + 0.1 * torch::randn({E, 3, 3});
  const at::Tensor trans0 = torch::randn({E, 3});
  std::vector<double> losses;
  std::vector<std::vector<at::Tensor>> grads;
  for (const PairwiseTerm* t : {&half, &full}) {
    const at::Tensor world = world0.clone().requires_grad_(), rot = rot0.clone().requires_grad_(),
                     trans = trans0.clone().requires_grad_();
    const at::Tensor loss = FusedPairwiseLoss(world, rot, trans, *t);
    losses.push_back(loss.item<double>());
    grads.push_back(torch::autograd::grad({loss}, {world, rot, trans}));
  }
  EXPECT_EQ(losses[0], losses[1]);  // same values in the same order
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(torch::equal(grads[0][k], grads[1][k])) << k;
}

}  // namespace
}  // namespace test3r::align
