#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <iostream>
#include <random>
#include <utility>
#include <vector>

#include "test3r/eval/metrics.h"
#include "test3r/model/weights.h"
#include "test3r/synth/synth.h"
#include "test3r/train/loss.h"
#include "test3r/train/pairs.h"
#include "test3r/train/trainer.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace test3r::train {
namespace {

model::ModelConfig TinyConfig() {
  model::ModelConfig c;
  c.enc_embed_dim = 64;
  c.enc_depth = 2;
  c.enc_num_heads = 2;
  c.dec_embed_dim = 48;
  c.dec_depth = 2;
  c.dec_num_heads = 2;
  c.pos_embed = "RoPE100";
  c.head_type = "linear";
  c.landscape_only = false;
  c.img_size = {64, 64};
  return c;
}

std::string WriteTinyDataset(const std::string& prefix, int scenes, int views) {
  const std::string dir = testing::MakeTempDir(prefix);
  synth::SynthOptions o;
  o.scenes = scenes;
  o.views = views;
  o.width = 64;
  o.height = 48;
  o.antialias = 1;
  o.seed = 3;
  synth::WriteDataset(o, dir);
  return dir;
}

eval::DatasetOptions DataOptions(const std::string& root) {
  eval::DatasetOptions d;
  d.root = root;
  d.size = 64;
  d.patch_size = 16;
  return d;
}

TEST(ConfRegr3dLoss, ScaledPredictionLeavesOnlyTheConfidenceTerm) {
  const at::Tensor gt1 = torch::rand({2, 4, 5, 3}) + 1;
  const at::Tensor gt2 = torch::rand({2, 4, 5, 3}) + 1;
  const at::Tensor valid = torch::ones({2, 4, 5}, torch::kBool);
  const at::Tensor conf = torch::full({2, 4, 5}, 2.0);
  // The normalisation makes the loss scale-invariant per pair.
  const PairLossTerms t = ConfRegr3dLoss(gt1 * 3, conf, gt2 * 3, conf, gt1, gt2, valid, valid, 0.2);
  EXPECT_NEAR(t.total.item<double>(), 2 * (-0.2 * std::log(2.0)), 1e-5);
  EXPECT_NEAR(t.regr1, 0.0, 1e-6);
}

TEST(ConfRegr3dLoss, HandComputedValueWithMaskedPixels) {
  // One pair, 1x2 pixels per view; the second pixel of view 2 is invalid and must not count.
  at::Tensor gt1 = torch::tensor({3.f, 0.f, 4.f, 0.f, 0.f, 5.f}).view({1, 1, 2, 3});
  at::Tensor gt2 = torch::tensor({0.f, 0.f, 5.f, 100.f, 0.f, 0.f}).view({1, 1, 2, 3});
  at::Tensor pred1 = torch::tensor({0.f, 0.f, 10.f, 0.f, 0.f, 10.f}).view({1, 1, 2, 3});
  at::Tensor pred2 = torch::tensor({0.f, 0.f, 10.f, -7.f, 1.f, 2.f}).view({1, 1, 2, 3});
  at::Tensor valid1 = torch::ones({1, 1, 2}, torch::kBool);
  at::Tensor valid2 = torch::tensor({true, false}).view({1, 1, 2});
  at::Tensor conf1 = torch::tensor({1.5f, 2.f}).view({1, 1, 2});
  at::Tensor conf2 = torch::tensor({3.f, 9.f}).view({1, 1, 2});
  // gt factor (5 + 5 + 5) / 3 = 5, pred factor (10 + 10 + 10) / 3 = 10: gt/5 and pred/10.
  // view 1 errors: |(0,0,1) - (0.6,0,0.8)| = sqrt(0.36 + 0.04), |(0,0,1) - (0,0,1)| = 0.
  const double e = std::sqrt(0.4);
  const double loss1 = ((e * 1.5 - 0.2 * std::log(1.5)) + (0 * 2 - 0.2 * std::log(2.0))) / 2;
  const double loss2 = 0 * 3 - 0.2 * std::log(3.0);
  const PairLossTerms t = ConfRegr3dLoss(pred1, conf1, pred2, conf2, gt1, gt2, valid1, valid2, 0.2);
  EXPECT_NEAR(t.total.item<double>(), loss1 + loss2, 1e-6);
  EXPECT_NEAR(t.regr1, e / 2, 1e-6);
}

TEST(TrainOptions, WarmupThenCosine) {
  TrainOptions o;
  o.steps = 100;
  o.warmup_steps = 10;
  o.lr = 1e-3;
  o.min_lr = 1e-5;
  EXPECT_NEAR(o.LearningRate(0), 1e-4, 1e-12);
  EXPECT_NEAR(o.LearningRate(9), 1e-3, 1e-12);
  EXPECT_NEAR(o.LearningRate(10), 1e-3, 1e-12);
  EXPECT_NEAR(o.LearningRate(55), 1e-5 + (1e-3 - 1e-5) * 0.5, 1e-9);
  EXPECT_NEAR(o.LearningRate(100), 1e-5, 1e-12);
}

TEST(PairSampler, GroundTruthIsInTheFirstCamera) {
  const std::string dir = WriteTinyDataset("train_pairs", 2, 3);
  const PairSampler data(eval::DatasetKind::kSynthetic, DataOptions(dir));
  EXPECT_EQ(data.num_scenes(), 2u);
  EXPECT_EQ(data.num_views(), 6u);
  std::mt19937_64 rng(0);
  const PairBatch b = data.Sample(3, rng);
  EXPECT_EQ(b.image1.sizes(), (std::vector<int64_t>{3, 3, 48, 64}));
  EXPECT_EQ(b.gt_pts1.sizes(), (std::vector<int64_t>{3, 48, 64, 3}));
  // View 1's own points in its camera: z is the depth and x / z follows the pixel grid.
  const at::Tensor z = b.gt_pts1.select(-1, 2);
  EXPECT_GT(z.min().item<double>(), 0.0);
  const at::Tensor u = b.gt_pts1.select(-1, 0) / z;
  EXPECT_GT((u.select(2, 63) - u.select(2, 0)).min().item<double>(), 0.0);
  EXPECT_TRUE(b.valid1.all().item<bool>());
}

TEST(Train, TwentyStepsLowerTheLossAndResumeContinues) {
  const std::string dir = WriteTinyDataset("train_steps", 2, 3);
  const PairSampler data(eval::DatasetKind::kSynthetic, DataOptions(dir));
  model::Dust3r net = model::RandomModel(TinyConfig(), 1);
  TrainOptions o;
  o.steps = 20;
  o.batch = 4;
  o.lr = 1e-3;
  o.warmup_steps = 2;
  o.save_every = 10;
  o.out_dir = testing::MakeTempDir("train_out");
  const TrainResult r = Train(net, data, o);
  ASSERT_EQ(r.log.size(), 20u);
  double first = 0, last = 0;
  for (int i = 0; i < 5; ++i) first += r.log[i].loss, last += r.log[15 + i].loss;
  EXPECT_LT(last, first) << "mean loss of steps 1-5 " << first / 5 << ", of 16-20 " << last / 5;
  for (const char* f : {"model.safetensors", "config.json", "loss.csv", "loss.png",
                        "checkpoint-00000020/model.safetensors", "checkpoint-00000020/config.json",
                        "checkpoint-00000020/optimizer.pt",
                        "checkpoint-00000020/trainer_state.json", "checkpoint-00000020/loss.csv"}) {
    EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(o.out_dir) / f)) << f;
  }
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(o.out_dir) / "checkpoint-00000010"))
      << "only the newest checkpoint is kept";
  EXPECT_EQ(ReadLossCsv(o.out_dir + "/loss.csv").size(), 20u);
  // The saved model reproduces the trained one.
  model::Dust3r loaded = model::LoadModel(o.out_dir);
  torch::NoGradGuard no_grad;
  const at::Tensor img = torch::rand({1, 3, 48, 64}) * 2 - 1;
  EXPECT_TRUE(
      torch::equal(net->forward(img, img).view1.pts3d, loaded->forward(img, img).view1.pts3d));

  // Resuming to 25 steps runs 5 more, from the saved state.
  o.steps = 25;
  model::Dust3r again = model::RandomModel(TinyConfig(), 7);
  const TrainResult more = Train(again, data, o, /*resume=*/true);
  EXPECT_EQ(more.first_step, 20);
  EXPECT_EQ(more.log.size(), 5u);
  EXPECT_EQ(ReadLossCsv(o.out_dir + "/loss.csv").size(), 25u);
  EXPECT_THROW(Train(again, data, o, true), Error);  // nothing left to do
}

// bf16 mixed precision: the same losses as fp32 within bf16 rounding, float32 master weights
// that keep updates far below bf16's resolution (which bf16 weights alone round away).
TEST(Train, Bf16MixedPrecisionKeepsFloat32MasterWeights) {
  const std::string dir = WriteTinyDataset("train_bf16", 1, 3);
  const PairSampler data(eval::DatasetKind::kSynthetic, DataOptions(dir));
  TrainOptions o;
  o.steps = 3;
  o.batch = 2;
  o.lr = 1e-7;  // an update of ~1e-7 relative: below bf16's 2^-8 resolution
  o.warmup_steps = 0;
  o.save_every = 0;
  std::vector<TrainResult> runs;
  for (const char* dtype : {"fp32", "bf16"}) {
    model::Dust3r net = model::RandomModel(TinyConfig(), 3);
    const at::Tensor before = net->enc_norm->weight.detach().clone();
    o.compute_dtype = dtype;
    o.out_dir = testing::MakeTempDir(std::string("train_") + dtype);
    runs.push_back(Train(net, data, o));
    for (const auto& p : net->parameters()) EXPECT_EQ(p.scalar_type(), torch::kFloat32) << dtype;
    const double change = (net->enc_norm->weight - before).abs().max().item<double>();
    EXPECT_GT(change, 0.0) << dtype << ": the master weights did not move";
    EXPECT_LT(change, 1e-5) << dtype;
    std::filesystem::remove_all(o.out_dir);
  }
  for (int k = 0; k < 3; ++k) {
    EXPECT_TRUE(std::isfinite(runs[1].log[k].loss));
    EXPECT_NEAR(runs[1].log[k].loss, runs[0].log[k].loss, 0.05 * std::abs(runs[0].log[k].loss))
        << "step " << k + 1;
  }
  o.compute_dtype = "fp16";
  model::Dust3r net = model::RandomModel(TinyConfig(), 3);
  EXPECT_THROW(Train(net, data, o), OptionError);
  std::filesystem::remove_all(dir);
}

TEST(Train, SameSeedSameLosses) {
  const std::string dir = WriteTinyDataset("train_seed", 1, 3);
  const PairSampler data(eval::DatasetKind::kSynthetic, DataOptions(dir));
  TrainOptions o;
  o.steps = 3;
  o.batch = 2;
  o.save_every = 0;
  std::vector<double> losses[2];
  for (int run = 0; run < 2; ++run) {
    o.out_dir = testing::MakeTempDir("train_seed_out");
    model::Dust3r net = model::RandomModel(TinyConfig(), 5);
    for (const auto& s : Train(net, data, o).log) losses[run].push_back(s.loss);
  }
  EXPECT_EQ(losses[0], losses[1]);
}

TEST(Train, RejectsBadOptions) {
  const std::string dir = WriteTinyDataset("train_bad", 1, 2);
  const PairSampler data(eval::DatasetKind::kSynthetic, DataOptions(dir));
  model::Dust3r net = model::RandomModel(TinyConfig(), 5);
  TrainOptions o;
  o.out_dir = testing::MakeTempDir("train_bad_out");
  o.steps = 0;
  EXPECT_THROW(Train(net, data, o), Error);
  o.steps = 2;
  EXPECT_THROW(Train(net, data, o, /*resume=*/true), Error);  // no checkpoint there
}

// The committed demo model (models/test3r_small) predicts the geometry of unseen scenes of its
// training style: normalised pointmap errors 0.23 (view 1) and 0.38 (view 2, in camera 1) when
// this test was written, against 1.4 for a random model of the same architecture.
TEST(BundledModel, PredictsUnseenInDomainScenes) {
  const char* source = std::getenv("TEST3R_SOURCE_DIR");
  if (source == nullptr) GTEST_SKIP() << "TEST3R_SOURCE_DIR is not set";
  const std::string model_dir = std::string(source) + "/models/test3r_small";
  if (!std::filesystem::exists(model_dir + "/model.safetensors"))
    GTEST_SKIP() << "no " << model_dir;
  const std::string dir = testing::MakeTempDir("bundled_model");
  synth::SynthOptions o;
  o.scenes = 2;
  o.views = 3;
  o.seed = 11;  // training used data seed 1
  synth::WriteDataset(o, dir);
  eval::DatasetOptions d;
  d.root = dir;
  d.size = 128;
  d.patch_size = 16;
  const PairSampler data(eval::DatasetKind::kSynthetic, d);
  std::mt19937_64 rng(0);
  const PairBatch b = data.Sample(8, rng);
  torch::NoGradGuard no_grad;
  for (const bool random : {false, true}) {
    model::Dust3r net = random
                            ? model::RandomModel(model::ReadConfigFile(model_dir + "/config.json"))
                            : model::LoadModel(model_dir);
    const model::PairOutput out = net->forward(b.image1, b.image2);
    const PairLossTerms t =
        ConfRegr3dLoss(out.view1.pts3d, out.view1.conf, out.view2.pts3d, out.view2.conf, b.gt_pts1,
                       b.gt_pts2, b.valid1, b.valid2, 0.2);
    std::cout << (random ? "random" : "bundled") << " model: regr1 " << t.regr1 << ", regr2 "
              << t.regr2 << "\n";
    if (random) {
      EXPECT_GT(t.regr1, 0.5);
    } else {
      EXPECT_LT(t.regr1, 0.35);
      EXPECT_LT(t.regr2, 0.5);
    }
  }
}

// The committed demo model (models/test3r_small) predicts the depth of unseen scenes of its
// training style: each pair's view-1 depth, median-scaled to the ground truth, against a constant
// depth (the "no skill" reference) and a random model of the same architecture. Scenes rendered
// here at the model's native size, seeds never used for training. When this test was written the
// model scored 0.217 against the constant's 0.418 (0.52x): a regression guard at 0.6x, short of
// issue 11's target of 0.5x, which this model does not reach (docs/results.md).
TEST(BundledModel, BeatsConstantDepthOnUnseenInDomainScenes) {
  const char* source = std::getenv("TEST3R_SOURCE_DIR");
  if (source == nullptr) GTEST_SKIP() << "TEST3R_SOURCE_DIR is not set";
  const std::string model_dir = std::string(source) + "/models/test3r_small";
  if (!std::filesystem::exists(model_dir + "/model.safetensors"))
    GTEST_SKIP() << "no " << model_dir;
  const model::ModelConfig config = model::ReadConfigFile(model_dir + "/config.json");
  const model::InputSize input = config.Input();
  const std::string dir = testing::MakeTempDir("bundled_model");
  synth::SynthOptions o;
  o.scenes = 3;
  o.views = 3;
  o.seed = 9001;  // training used data seed 1
  o.width = input.size;
  o.height = input.LandscapeHeight();
  synth::WriteDataset(o, dir);
  eval::DatasetOptions d;
  d.root = dir;
  d.size = input.size;
  d.patch_size = input.patch_size;
  const PairSampler data(eval::DatasetKind::kSynthetic, d);
  std::mt19937_64 rng(0);
  const PairBatch b = data.Sample(12, rng);
  torch::NoGradGuard no_grad;
  const auto depth_abs_rel = [&b](const at::Tensor& pts3d) {
    std::vector<eval::ViewDepthMetrics> views, constant;
    for (int64_t i = 0; i < pts3d.size(0); ++i) {
      const at::Tensor valid = b.valid1[i].reshape({-1});
      const at::Tensor gt =
          torch::where(valid, b.gt_pts1[i].select(-1, 2).reshape({-1}), torch::zeros({1}))
              .contiguous();
      const at::Tensor pred = pts3d[i].select(-1, 2).reshape({-1}).contiguous();
      const std::vector<float> g(gt.data_ptr<float>(), gt.data_ptr<float>() + gt.numel());
      views.push_back(eval::EvaluateViewDepth(
          std::vector<float>(pred.data_ptr<float>(), pred.data_ptr<float>() + pred.numel()), g));
      constant.push_back(eval::EvaluateViewDepth(std::vector<float>(g.size(), 1), g));
    }
    return std::pair{eval::MeanViewDepth(views).abs_rel, eval::MeanViewDepth(constant).abs_rel};
  };
  double bundled = 0, random = 0, constant = 0;
  for (const bool is_random : {false, true}) {
    model::Dust3r net = is_random ? model::RandomModel(config) : model::LoadModel(model_dir);
    const model::PairOutput out = net->forward(b.image1, b.image2);
    const auto [abs_rel, constant_abs_rel] = depth_abs_rel(out.view1.pts3d);
    (is_random ? random : bundled) = abs_rel;
    constant = constant_abs_rel;
  }
  std::cout << "depth AbsRel: bundled " << bundled << ", random " << random << ", constant "
            << constant << "\n";
  EXPECT_LE(bundled, 0.6 * constant);
  EXPECT_LT(bundled, random);
}

}  // namespace
}  // namespace test3r::train
