#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <iostream>

#ifdef TEST3R_HAVE_IMAGE_IO
#include "test3r/image/image.h"
#endif
#include "test3r/io/safetensors.h"
#include "test3r/model/model_testing.h"
#include "test3r/model/weights.h"
#include "test3r/ttt/tuner.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace test3r::ttt {
namespace {

using model::PromptOrder;
using model::PromptVariant;

void ExpectParity(const at::Tensor& ours, const at::Tensor& ref, const std::string& what) {
  const double max_ref = ref.abs().max().item<double>();
  const double err = (ours.to(torch::kFloat64).reshape(ref.sizes()) - ref.to(torch::kFloat64))
                         .abs()
                         .max()
                         .item<double>();
  EXPECT_LE(err, 1e-4 * max_ref + 1e-5) << what << ": max err " << err << ", max|ref| " << max_ref;
  std::cout << "[parity] " << what << ": max|ours-ref|/max|ref| = " << err / max_ref << "\n";
}

class PromptParity : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(2);
    if (testing::FixturesDir().empty()) return;
    model_ = model::LoadModel(testing::FixturesDir() + "/model_small");
    FreezeWeights(model_);
  }
  model::Prompts Make(const at::Tensor& tokens, PromptVariant v, PromptOrder o) {
    model::Prompts p;
    p.tokens = tokens.clone();
    p.variant = v;
    p.order = o;
    return p;
  }
  void CheckOutputs(const io::TensorFile& f, const std::string& prefix) {
    torch::NoGradGuard no_grad;
    model::PairOutput out = model_->forward(f.at("img1"), f.at("img2"));
    ExpectParity(out.view1.pts3d, f.at(prefix + ".pts3d_1"), prefix + ".pts3d_1");
    ExpectParity(out.view1.conf, f.at(prefix + ".conf_1"), prefix + ".conf_1");
    ExpectParity(out.view2.pts3d, f.at(prefix + ".pts3d_2"), prefix + ".pts3d_2");
    ExpectParity(out.view2.conf, f.at(prefix + ".conf_2"), prefix + ".conf_2");
  }
  // Loss, gradient, one AdamW step (lr 1e-3) and the 4-step loss sequence of the TTT fixture.
  void CheckTtt(const io::TensorFile& f, PromptOrder order, bool low_memory) {
    model::Prompts p = Make(f.at("P_deep"), PromptVariant::kDeep, order);
    p.tokens.set_requires_grad(true);
    model_->set_prompts(p);
    model_->set_checkpointing(low_memory);
    torch::optim::AdamW opt(
        {p.tokens}, torch::optim::AdamWOptions(1e-3).betas({0.9, 0.95}).weight_decay(0).eps(1e-8));
    const at::Tensor ref_losses = f.at("ttt.losses");
    for (int step = 0; step < 4; ++step) {
      opt.zero_grad();
      at::Tensor loss = TripletLoss(model_, f.at("ttt.ref"), f.at("ttt.src1"), f.at("ttt.src2"));
      loss.backward();
      const double expected = ref_losses[step].item<double>();
      EXPECT_NEAR(loss.item<double>(), expected, 1e-4 * expected) << "loss at step " << step;
      if (step == 0) {
        const double ref_loss = f.at("ttt.loss").item<double>();
        EXPECT_NEAR(loss.item<double>(), ref_loss, 1e-5 * ref_loss);
        const at::Tensor g_ref = f.at("ttt.grad").to(torch::kFloat64);
        const double gmax = g_ref.abs().max().item<double>();
        const at::Tensor g = p.tokens.grad().to(torch::kFloat64);
        const double gerr = (g - g_ref).abs().max().item<double>();
        EXPECT_LE(gerr, 1e-3 * gmax);
        std::cout << "[parity] ttt loss rel err " << std::abs(loss.item<double>() / ref_loss - 1)
                  << ", grad err / max|g| " << gerr / gmax << "\n";
        opt.step();
        const at::Tensor well_conditioned = g_ref.abs() >= 1e-6 * gmax;
        const at::Tensor diff = (p.tokens.detach().to(torch::kFloat64) -
                                 f.at("ttt.P_after_one_step").to(torch::kFloat64))
                                    .abs();
        const double perr = diff.masked_select(well_conditioned).max().item<double>();
        EXPECT_LE(perr, 1e-5);
        std::cout << "[parity] P after one AdamW step max abs err " << perr << "\n";
        if (order == PromptOrder::kOfficial) {  // the last set is never used
          EXPECT_EQ(g[2].abs().max().item<double>(), 0.0);
        }
      } else {
        opt.step();
      }
    }
  }
  model::Dust3r model_{nullptr};
};

TEST_F(PromptParity, DeepAndShallowOutputs) {
  TEST3R_REQUIRE_FIXTURES();
  const io::TensorFile f =
      io::LoadSafetensors(testing::FixturesDir() + "/prompts_small/prompts.safetensors");
  model_->set_prompts(Make(f.at("P_deep"), PromptVariant::kDeep, PromptOrder::kPaper));
  CheckOutputs(f, "deep");
  model_->set_prompts(Make(f.at("P_shallow"), PromptVariant::kShallow, PromptOrder::kPaper));
  CheckOutputs(f, "shallow");
}

TEST_F(PromptParity, OfficialOrderOutputs) {
  TEST3R_REQUIRE_FIXTURES();
  const io::TensorFile f = io::LoadSafetensors(testing::FixturesDir() +
                                               "/prompts_small/prompts_test3r_order.safetensors");
  model_->set_prompts(Make(f.at("P_deep"), PromptVariant::kDeep, PromptOrder::kOfficial));
  CheckOutputs(f, "deep");
}

TEST_F(PromptParity, TestTimeTrainingStep) {
  TEST3R_REQUIRE_FIXTURES();
  CheckTtt(io::LoadSafetensors(testing::FixturesDir() + "/prompts_small/prompts.safetensors"),
           PromptOrder::kPaper, /*low_memory=*/false);
}

TEST_F(PromptParity, TestTimeTrainingStepOfficialOrder) {
  TEST3R_REQUIRE_FIXTURES();
  CheckTtt(io::LoadSafetensors(testing::FixturesDir() +
                               "/prompts_small/prompts_test3r_order.safetensors"),
           PromptOrder::kOfficial, /*low_memory=*/false);
}

// Tune's default: activations recomputed in backward, the same parity against upstream.
TEST_F(PromptParity, TestTimeTrainingStepWithCheckpointing) {
  TEST3R_REQUIRE_FIXTURES();
  CheckTtt(io::LoadSafetensors(testing::FixturesDir() + "/prompts_small/prompts.safetensors"),
           PromptOrder::kPaper, /*low_memory=*/true);
}

TEST_F(PromptParity, TestTimeTrainingStepOfficialOrderWithCheckpointing) {
  TEST3R_REQUIRE_FIXTURES();
  CheckTtt(io::LoadSafetensors(testing::FixturesDir() +
                               "/prompts_small/prompts_test3r_order.safetensors"),
           PromptOrder::kOfficial, /*low_memory=*/true);
}

TEST_F(PromptParity, WeightsGetNoGradient) {
  TEST3R_REQUIRE_FIXTURES();
  const io::TensorFile f =
      io::LoadSafetensors(testing::FixturesDir() + "/prompts_small/prompts.safetensors");
  model::Prompts p = Make(f.at("P_deep"), PromptVariant::kDeep, PromptOrder::kPaper);
  p.tokens.set_requires_grad(true);
  model_->set_prompts(p);
  TripletLoss(model_, f.at("ttt.ref"), f.at("ttt.src1"), f.at("ttt.src2")).backward();
  for (const auto& w : model_->parameters(true)) {
    EXPECT_FALSE(w.requires_grad());
    EXPECT_FALSE(w.grad().defined());
  }
  EXPECT_TRUE(p.tokens.grad().defined());
}

TEST(Prompts, ZeroLengthPromptsChangeNothing) {
  model::Dust3r net = model::RandomModel(model::TinyTestConfig(2, 2), 3);
  torch::NoGradGuard no_grad;
  const at::Tensor a = torch::rand({1, 3, 32, 48}), b = torch::rand({1, 3, 32, 48});
  model::PairOutput plain = net->forward(a, b);
  net->set_prompts(model::ZeroPrompts(2, 32, 0, PromptVariant::kDeep));
  model::PairOutput empty = net->forward(a, b);
  EXPECT_TRUE(torch::equal(plain.view1.pts3d, empty.view1.pts3d));
  EXPECT_TRUE(torch::equal(plain.view2.conf, empty.view2.conf));
  net->set_prompts(model::ZeroPrompts(2, 32, 4, PromptVariant::kDeep));
  EXPECT_FALSE(torch::equal(plain.view1.pts3d, net->forward(a, b).view1.pts3d));  // prompts do act
}

TEST(Prompts, FullSizeDeepPromptsHoldThePapersCount) {
  EXPECT_EQ(model::ZeroPrompts(24, 1024, 32, PromptVariant::kDeep).tokens.numel(), 786432);
  EXPECT_EQ(model::ZeroPrompts(24, 1024, 32, PromptVariant::kShallow).tokens.numel(), 32768);
}

TEST(Prompts, FileRoundTripAndValidation) {
  const std::string dir = testing::MakeTempDir("t3prompts");
  model::Prompts p = model::ZeroPrompts(3, 8, 2, PromptVariant::kShallow, PromptOrder::kPaper);
  p.tokens.uniform_();
  model::SavePrompts(dir + "/p.safetensors", p);
  model::Prompts q = model::LoadPrompts(dir + "/p.safetensors", 3, 8);
  EXPECT_EQ(q.variant, PromptVariant::kShallow);
  EXPECT_TRUE(torch::equal(p.tokens, q.tokens));
  try {
    model::LoadPrompts(dir + "/p.safetensors", 3, 16);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("p.safetensors"), std::string::npos);
  }
  std::filesystem::remove_all(dir);
}

TripletOptions PaperRule(bool distinct_sources, uint64_t seed) {
  TripletOptions o;
  o.distinct_sources = distinct_sources;
  o.seed = seed;
  return o;
}

TEST(Triplets, AllOrderedTripletsCappedAndSeeded) {
  EXPECT_EQ(MakeTriplets(4, {}).size(), 64u);
  EXPECT_EQ(MakeTriplets(4, PaperRule(true, 0)).size(), 48u);
  auto a = MakeTriplets(7, PaperRule(false, 5)), b = MakeTriplets(7, PaperRule(false, 5));
  ASSERT_EQ(a.size(), 165u);
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].src2, b[i].src2);
  for (const auto& t : MakeTriplets(3, PaperRule(true, 0))) EXPECT_NE(t.src1, t.src2);
}

TEST(Triplets, FromTheSceneGraphBothSourcesAdjacentAndLinearBudget) {
  // A sequence graph: each image adjacent to the two before and the two after it.
  auto window = [](int n) {
    std::vector<std::vector<int>> adjacent(n);
    for (int i = 0; i < n; ++i)
      for (int j = std::max(0, i - 2); j <= std::min(n - 1, i + 2); ++j)
        if (j != i) adjacent[i].push_back(j);
    return adjacent;
  };
  for (int n : {8, 32, 128}) {
    TripletOptions o;
    o.neighbours = window(n);
    o.max_triplets = 100000;
    const std::vector<Triplet> t = MakeTriplets(n, o);
    EXPECT_EQ(t.size(), static_cast<size_t>(o.per_image * n)) << n;  // linear in n
    std::vector<int> as_ref(n, 0);
    for (const Triplet& x : t) {
      EXPECT_LE(std::abs(x.src1 - x.ref), 2);
      EXPECT_LE(std::abs(x.src2 - x.ref), 2);
      EXPECT_NE(x.src1, x.src2);
      EXPECT_NE(x.src1, x.ref);
      EXPECT_NE(x.src2, x.ref);
      ++as_ref[x.ref];
    }
    // Refs take turns: each has per_image triplets, or all it has (the sequence's two ends, with
    // two neighbours, have two), and others make up for them by one round at most.
    for (int r = 0; r < n; ++r) {
      const int degree = static_cast<int>(o.neighbours[r].size());
      EXPECT_GE(as_ref[r], std::min(o.per_image, degree * (degree - 1))) << r;
      EXPECT_LE(as_ref[r], o.per_image + 1) << r;
    }
    EXPECT_EQ(MakeTriplets(n, o).size(), t.size());
    o.max_triplets = 50;  // the hard cap
    EXPECT_EQ(MakeTriplets(n, o).size(), std::min<size_t>(50, o.per_image * n));
  }
  TripletOptions o;
  o.neighbours = window(6);
  const std::vector<Triplet> a = MakeTriplets(6, o), b = MakeTriplets(6, o);
  for (size_t i = 0; i < a.size(); ++i)
    EXPECT_EQ(a[i].src1 * 10 + a[i].src2, b[i].src1 * 10 + b[i].src2);
  o.neighbours = {{1}, {0}};  // no image has two neighbours
  EXPECT_THROW(MakeTriplets(2, o), Error);
  o.neighbours = window(6);
  EXPECT_THROW(MakeTriplets(7, o), Error);  // graph of another scene
}

// The scale-invariant variant compares shapes: a pointmap and a shrunk copy of it agree, which the
// paper's L1 rewards as lower loss the more both shrink.
TEST(ConsistencyLoss, ScaleInvariantIgnoresAGlobalScale) {
  const at::Tensor x = torch::rand({6, 8, 3}) + 0.5;
  EXPECT_NEAR(PointmapConsistency(x, 0.5 * x, ConsistencyLoss::kScaleInvariant).item<double>(), 0,
              1e-6);
  EXPECT_GT(PointmapConsistency(x, 0.5 * x, ConsistencyLoss::kL1).item<double>(), 0.1);
  EXPECT_LT(PointmapConsistency(0.1 * x, 0.05 * x, ConsistencyLoss::kL1).item<double>(),
            PointmapConsistency(x, 0.5 * x, ConsistencyLoss::kL1).item<double>());
  const at::Tensor y = x + torch::rand({6, 8, 3});
  EXPECT_NEAR(PointmapConsistency(x, y, ConsistencyLoss::kScaleInvariant).item<double>(),
              PointmapConsistency(3 * x, 3 * y, ConsistencyLoss::kScaleInvariant).item<double>(),
              1e-6);
  EXPECT_EQ(ParseConsistencyLoss("scale-invariant"), ConsistencyLoss::kScaleInvariant);
  EXPECT_STREQ(ToString(ParseConsistencyLoss("l1")), "l1");
  EXPECT_THROW(ParseConsistencyLoss("l2"), OptionError);
}

#ifdef TEST3R_HAVE_IMAGE_IO
// Behaviour: on real photos, with the fixture model, TTT lowers the self-supervised loss.
TEST(TestTimeTraining, LowersTheConsistencyLossOnTheSampleScenes) {
  TEST3R_REQUIRE_FIXTURES();
  torch::set_num_threads(2);
  model::Dust3r net = model::LoadModel(testing::FixturesDir() + "/model_small");
  for (const std::string scene : {"chateau", "nle_tower"}) {
    std::vector<std::string> paths = image::ListImages(testing::SharedDir() + "/samples/" + scene);
    if (paths.size() > 3) paths.resize(3);
    std::vector<at::Tensor> images;
    for (const auto& p : paths) images.push_back(image::LoadImage(p, {224, 16}).tensor);
    TuneOptions o;
    o.prompt_length = 8;
    o.lr = 1e-3;
    o.epochs = 2;
    o.triplets.distinct_sources = true;
    o.triplets.max_triplets = 6;
    TuneResult r = Tune(net, images, o);
    std::cout << scene << ": " << r.num_triplets << " triplets, mean |X1-X2| before "
              << r.consistency_before << ", after " << r.consistency_after << "\n";
    EXPECT_LT(r.consistency_after, r.consistency_before) << scene;
  }
}

#else
TEST(TestTimeTraining, LowersTheConsistencyLossOnTheSampleScenes) {
  GTEST_SKIP() << "built without the image module (TEST3R_CORE_ONLY): the sample photos cannot "
                  "be decoded";
}
#endif  // TEST3R_HAVE_IMAGE_IO

}  // namespace
}  // namespace test3r::ttt

namespace test3r::ttt {
namespace {

// Tune's low-memory default gives the gradients of the full graph for a whole triplet (one
// encoder batch of three, both pairs in one decoder batch), for a linear and a DPT head.
TEST(TestTimeTraining, CheckpointedTripletGradientsMatchTheFullGraph) {
  for (const char* head : {"linear", "dpt"}) {
    model::Dust3r net = model::RandomModel(model::TinyTestConfig(3, 4, head), 5);
    FreezeWeights(net);
    model::Prompts p = model::ZeroPrompts(3, 32, 2, PromptVariant::kDeep);
    p.tokens = (torch::randn(p.tokens.sizes()) * 0.1).set_requires_grad(true);
    net->set_prompts(p);
    torch::manual_seed(2);
    const at::Tensor ref = torch::rand({1, 3, 32, 48}), s1 = torch::rand({1, 3, 32, 48}),
                     s2 = torch::rand({1, 3, 32, 48});
    auto gradient = [&](bool low_memory) {
      net->set_checkpointing(low_memory);
      p.tokens.mutable_grad() = at::Tensor();
      TripletLoss(net, ref, s1, s2).backward();
      net->set_checkpointing(false);
      return p.tokens.grad().clone();
    };
    const at::Tensor full = gradient(false), low = gradient(true);
    const double scale = full.abs().max().item<double>();
    ASSERT_GT(scale, 0.0) << head;
    EXPECT_LE((low - full).abs().max().item<double>(), 1e-5 * scale) << head;
  }
}

}  // namespace
}  // namespace test3r::ttt
