#include "test3r/model/checkpoint.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "test3r/model/dust3r.h"
#include "test3r/model/model_testing.h"
#include "test3r/model/weights.h"
#include "test3r/util/error.h"

namespace test3r::model {
namespace {

TEST(Checkpointed, GivesTheGradientsOfThePlainGraph) {
  torch::manual_seed(0);
  const at::Tensor x = torch::randn({4, 5}, torch::requires_grad());
  const at::Tensor w = torch::randn({5, 3}, torch::requires_grad());
  const at::Tensor constant = torch::randn({4, 3});
  int calls = 0;
  Segment fn = [&](const std::vector<at::Tensor>& in) {
    ++calls;
    at::Tensor h = torch::matmul(in[0], in[1]).tanh();
    return std::vector<at::Tensor>{h * in[2], h.sum(1)};
  };
  std::vector<at::Tensor> plain = fn({x, w, constant});
  (plain[0].square().sum() + plain[1].sum()).backward();
  const at::Tensor gx = x.grad().clone(), gw = w.grad().clone();
  x.mutable_grad() = at::Tensor();
  w.mutable_grad() = at::Tensor();

  calls = 0;
  std::vector<at::Tensor> outs = Checkpointed(fn, {x, w, constant});
  EXPECT_EQ(calls, 1);
  EXPECT_TRUE(outs[0].requires_grad());
  (outs[0].square().sum() + outs[1].sum()).backward();
  EXPECT_EQ(calls, 2);  // recomputed once in backward
  EXPECT_TRUE(torch::allclose(x.grad(), gx, 1e-6, 1e-7));
  EXPECT_TRUE(torch::allclose(w.grad(), gw, 1e-6, 1e-7));
}

TEST(Checkpointed, AnUnusedOutputGetsNoGradient) {
  const at::Tensor x = torch::randn({3}, torch::requires_grad());
  Segment fn = [](const std::vector<at::Tensor>& in) {
    return std::vector<at::Tensor>{in[0] * 2, in[0].exp()};
  };
  Checkpointed(fn, {x})[0].sum().backward();
  EXPECT_TRUE(torch::allclose(x.grad(), torch::full({3}, 2.0)));
}

// Prompt gradients of one triplet-like loss through encoder, decoders and head 1, with and
// without checkpointing, on portrait and landscape views (separate encoder calls).
TEST(Checkpointing, PromptGradientsMatchTheFullGraph) {
  Dust3r net = RandomModel(TinyTestConfig(3, 4, "dpt"), 7);
  for (auto& p : net->parameters(true)) p.set_requires_grad(false);
  Prompts prompts = ZeroPrompts(3, 32, 4, PromptVariant::kDeep);
  prompts.tokens = (torch::randn(prompts.tokens.sizes()) * 0.1).set_requires_grad(true);
  net->set_prompts(prompts);
  const at::Tensor a = torch::rand({1, 3, 48, 32}), b = torch::rand({1, 3, 32, 48});
  auto gradient = [&](bool low_memory) {
    net->set_checkpointing(low_memory);
    prompts.tokens.mutable_grad() = at::Tensor();
    Decoded d = net->decode(net->encode(a), net->encode(b));
    at::Tensor loss = net->head(1, d.view1, 48, 32).pts3d.abs().mean() +
                      net->head(2, d.view2, 32, 48).pts3d.square().mean();
    loss.backward();
    net->set_checkpointing(false);
    return prompts.tokens.grad().clone();
  };
  const at::Tensor full = gradient(false), low = gradient(true);
  ASSERT_GT(full.abs().max().item<double>(), 0.0);
  EXPECT_LE((low - full).abs().max().item<double>(), 1e-5 * full.abs().max().item<double>());
}

TEST(Checkpointing, RefusesWeightsThatWantGradients) {
  Dust3r net = RandomModel(TinyTestConfig(3, 4, "dpt"), 1);
  EXPECT_THROW(net->set_checkpointing(true), Error);
  EXPECT_FALSE(net->checkpointing());
}

}  // namespace
}  // namespace test3r::model
