#include "test3r/model/dust3r.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <iostream>

#include "test3r/io/safetensors.h"
#include "test3r/model/model_testing.h"
#include "test3r/model/weights.h"
#include "test3r/util/testing.h"

namespace test3r::model {
namespace {

// The parity bound for network outputs and intermediates, per tensor.
void ExpectParity(const at::Tensor& ours_in, const at::Tensor& ref_in, const std::string& what) {
  at::Tensor ours = ours_in.to(torch::kFloat64).reshape(ref_in.sizes());
  at::Tensor ref = ref_in.to(torch::kFloat64);
  ASSERT_EQ(ours_in.numel(), ref_in.numel()) << what;
  const double max_ref = ref.abs().max().item<double>();
  const double max_err = (ours - ref).abs().max().item<double>();
  const double bound = 1e-4 * max_ref + 1e-5;
  EXPECT_LE(max_err, bound) << what << ": max|ours-ref| = " << max_err
                            << ", max|ref| = " << max_ref;
  std::cout << "[parity] " << what << ": max|ours-ref|/max|ref| = " << max_err / max_ref << "\n";
}

class ModelParity : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override { torch::set_num_threads(2); }
};

TEST_P(ModelParity, PairsMatchUpstream) {
  TEST3R_REQUIRE_FIXTURES();
  const std::string dir = testing::FixturesDir() + "/" + GetParam();
  Dust3r model = LoadModel(dir);
  const io::TensorFile pairs = io::LoadSafetensors(dir + "/pairs.safetensors");
  torch::NoGradGuard no_grad;
  int cases = 0;
  for (const std::string c : {"case_a", "case_b", "case_c"}) {
    if (!pairs.has(c + ".img1")) continue;
    ++cases;
    PairOutput out = model->forward(pairs.at(c + ".img1"), pairs.at(c + ".img2"));
    ExpectParity(out.view1.pts3d, pairs.at(c + ".pts3d_1"), c + ".pts3d_1");
    ExpectParity(out.view1.conf, pairs.at(c + ".conf_1"), c + ".conf_1");
    ExpectParity(out.view2.pts3d, pairs.at(c + ".pts3d_2"), c + ".pts3d_2");
    ExpectParity(out.view2.conf, pairs.at(c + ".conf_2"), c + ".conf_2");
  }
  EXPECT_GE(cases, 2);
}

TEST_P(ModelParity, IntermediatesMatchUpstream) {
  TEST3R_REQUIRE_FIXTURES();
  const std::string dir = testing::FixturesDir() + "/" + GetParam();
  Dust3r model = LoadModel(dir);
  const io::TensorFile pairs = io::LoadSafetensors(dir + "/pairs.safetensors");
  torch::NoGradGuard no_grad;
  const std::string c = "case_a.";
  // Upstream encodes both images as one batch of two.
  Encoded both = model->encode(torch::cat({pairs.at(c + "img1"), pairs.at(c + "img2")}), true);
  ExpectParity(both.patch_embed.slice(0, 0, 1), pairs.at(c + "patch_embed1"), "patch_embed1");
  if (pairs.has(c + "pos1"))
    ExpectParity(both.positions.slice(0, 0, 1), pairs.at(c + "pos1"), "pos1");
  Encoded e1{
      both.tokens.slice(0, 0, 1), both.positions.slice(0, 0, 1), both.height, both.width, {}};
  Encoded e2{both.tokens.slice(0, 1), both.positions.slice(0, 1), both.height, both.width, {}};
  ExpectParity(e1.tokens, pairs.at(c + "enc1"), "enc1");
  ExpectParity(e2.tokens, pairs.at(c + "enc2"), "enc2");
  Decoded d = model->decode(e1, e2);
  ExpectParity(model->decoder_embed(e1.tokens), pairs.at(c + "decoder_embed1"), "decoder_embed1");
  ExpectParity(model->decoder_embed(e2.tokens), pairs.at(c + "decoder_embed2"), "decoder_embed2");
  const int depth = model->config().dec_depth;
  for (int k = 0; k + 1 < depth; ++k) {
    const std::string b = std::to_string(k);
    if (!pairs.has(c + "dec1_block" + b)) continue;
    ExpectParity(d.view1[k + 1], pairs.at(c + "dec1_block" + b), "dec1_block" + b);
    ExpectParity(d.view2[k + 1], pairs.at(c + "dec2_block" + b), "dec2_block" + b);
  }
  ExpectParity(d.view1.back(), pairs.at(c + "dec1_last"), "dec1_last");
  ExpectParity(d.view2.back(), pairs.at(c + "dec2_last"), "dec2_last");
  HeadOutput h1 = model->head(1, d.view1, e1.height, e1.width);
  HeadOutput h2 = model->head(2, d.view2, e2.height, e2.width);
  if (model->config().is_dpt()) {
    ExpectParity(h1.raw, pairs.at(c + "head1_raw"), "head1_raw");
    ExpectParity(h2.raw, pairs.at(c + "head2_raw"), "head2_raw");
  } else {  // the fixture holds the linear projection before pixel_shuffle
    auto proj = [](const std::shared_ptr<HeadImpl>& head, const LayerTokens& t) {
      return std::dynamic_pointer_cast<LinearHeadImpl>(head)->proj(t.back());
    };
    ExpectParity(proj(model->downstream_head1, d.view1), pairs.at(c + "head1_raw"), "head1_raw");
    ExpectParity(proj(model->downstream_head2, d.view2), pairs.at(c + "head2_raw"), "head2_raw");
  }
}

INSTANTIATE_TEST_SUITE_P(Fixtures, ModelParity, ::testing::Values("model_small", "model_linear"));

TEST(ModelLoading, PthCheckpointGivesTheSameOutputs) {
  TEST3R_REQUIRE_FIXTURES();
  torch::set_num_threads(2);
  const std::string dir = testing::FixturesDir() + "/model_small";
  Dust3r from_pth = LoadModel(dir + "/checkpoint.pth");
  Dust3r from_st = LoadModel(dir);
  EXPECT_FALSE(from_pth->config().landscape_only);
  EXPECT_EQ(from_pth->config().patch_embed_cls, "PatchEmbedDust3R");
  const io::TensorFile pairs = io::LoadSafetensors(dir + "/pairs.safetensors");
  torch::NoGradGuard no_grad;
  PairOutput a = from_pth->forward(pairs.at("case_b.img1"), pairs.at("case_b.img2"));
  PairOutput b = from_st->forward(pairs.at("case_b.img1"), pairs.at("case_b.img2"));
  EXPECT_TRUE(torch::equal(a.view1.pts3d, b.view1.pts3d));
  EXPECT_TRUE(torch::equal(a.view2.conf, b.view2.conf));
  ExpectParity(a.view2.pts3d, pairs.at("case_b.pts3d_2"), "pth case_b.pts3d_2");
}

TEST(ModelLoading, InfersFixtureDptDimsWithoutTheExtraKey) {
  TEST3R_REQUIRE_FIXTURES();
  Checkpoint ck = ReadCheckpoint(testing::FixturesDir() + "/model_small/model.safetensors");
  EXPECT_EQ(ck.config.dpt.feature_dim, 32);
  EXPECT_EQ(ck.config.dpt.last_dim, 16);
  EXPECT_EQ(ck.config.dpt.layer_dims, (std::array<int, 4>{16, 32, 64, 128}));
  EXPECT_EQ(ck.config.dpt.hooks, (std::array<int, 4>{0, 6, 9, 12}));
  EXPECT_EQ(ck.dtype, "F32");
}

ModelConfig Dust3rLarge512Dpt() {
  nlohmann::json j = {{"output_mode", "pts3d"}, {"head_type", "dpt"},     {"enc_embed_dim", 1024},
                      {"enc_depth", 24},        {"enc_num_heads", 16},    {"dec_embed_dim", 768},
                      {"dec_depth", 12},        {"dec_num_heads", 12},    {"img_size", {512, 512}},
                      {"pos_embed", "RoPE100"}, {"landscape_only", false}};
  return ModelConfig::FromJson(j, "test");
}

TEST(ModelArchitecture, FullSizeDptHasThePapersParameterCount) {
  Dust3r model(Dust3rLarge512Dpt());
  const ParameterCounts counts = CountParameters(*model);
  EXPECT_NEAR(counts.total() / 1e6, 571.17, 0.1);
}

TEST(ModelArchitecture, PortraitAndMixedSizesRunUntransposed) {
  Dust3r model = RandomModel(TinyTestConfig(1, 2), 1);
  torch::NoGradGuard no_grad;
  PairOutput out = model->forward(torch::rand({1, 3, 64, 32}), torch::rand({1, 3, 32, 48}));
  EXPECT_EQ(out.view1.pts3d.sizes(), (std::vector<int64_t>{1, 64, 32, 3}));
  EXPECT_EQ(out.view2.pts3d.sizes(), (std::vector<int64_t>{1, 32, 48, 3}));
  EXPECT_GE(out.view2.conf.min().item<float>(), 1.0f);
}

// MASt3R checkpoints (catmlp+dpt head with local features, pts3d+desc output) load with their own
// parameter names; the descriptor branch is read and kept, the pointmap path is DUSt3R's.
TEST(ModelLoading, MastrLayoutRandomModelRoundTrips) {
  ModelConfig c = ModelConfig::FromJson({{"enc_embed_dim", 32},
                                         {"enc_depth", 4},
                                         {"enc_num_heads", 2},
                                         {"dec_embed_dim", 32},
                                         {"dec_depth", 4},
                                         {"dec_num_heads", 2},
                                         {"pos_embed", "RoPE100"},
                                         {"head_type", "catmlp+dpt"},
                                         {"output_mode", "pts3d+desc24"},
                                         {"two_confs", true},
                                         {"landscape_only", false}},
                                        "mast3r-like");
  Dust3r model = RandomModel(c, 3);
  const auto names = model->named_parameters(true);
  EXPECT_NE(names.find("downstream_head1.head_local_features.fc1.weight"), nullptr);
  EXPECT_NE(names.find("downstream_head2.dpt.head.4.weight"), nullptr);
  const std::string dir = testing::MakeTempDir("mast3r_layout");
  SaveModel(model, dir);
  Dust3r loaded = LoadModel(dir);
  EXPECT_EQ(loaded->config().local_feat_dim, 24);
  EXPECT_TRUE(loaded->config().two_confs);
  torch::NoGradGuard no_grad;
  const at::Tensor a = torch::rand({1, 3, 32, 48}) * 2 - 1, b = torch::rand({1, 3, 32, 48}) * 2 - 1;
  const PairOutput x = model->forward(a, b), y = loaded->forward(a, b);
  EXPECT_EQ(x.view1.pts3d.sizes(), (std::vector<int64_t>{1, 32, 48, 3}));
  EXPECT_TRUE(torch::equal(x.view1.pts3d, y.view1.pts3d));
  EXPECT_TRUE(torch::equal(x.view2.conf, y.view2.conf));
}

// Which weights set_matmul_dtype converts: the blocks' linear layers, with `heads` (bf16 only)
// every layer of the heads too; the embeddings, LayerNorms and the mask token stay float32 (what
// Bf16PairFlopShares counts), and the names do not change. A backward through the bf16 blocks
// and heads reaches float32 inputs.
class MixedPrecisionHeads : public ::testing::TestWithParam<std::string> {};

TEST_P(MixedPrecisionHeads, BlocksAndHeadsTurnBf16EmbeddingsAndNormsStayFloat32) {
  Dust3r model = RandomModel(TinyTestConfig(2, 2, GetParam()), 2);
  std::vector<std::string> names_before;
  for (const auto& p : model->named_parameters(true)) names_before.push_back(p.key());
  auto expected_dtype = [](const std::string& name, at::ScalarType dtype, bool heads) {
    const bool block = name.rfind("enc_blocks.", 0) == 0 || name.rfind("dec_blocks", 0) == 0;
    const bool head = name.rfind("downstream_head", 0) == 0;
    const bool norm = name.find("norm") != std::string::npos;
    if (block && !norm) return dtype;
    if (head && heads && dtype == torch::kBFloat16) return dtype;
    return torch::kFloat32;
  };
  // Plain bf16 and fp16 (CUDA; only the dtypes are checked here) keep the heads float32.
  for (const auto& [dtype, heads] : std::vector<std::pair<at::ScalarType, bool>>{
           {torch::kBFloat16, false}, {torch::kFloat16, true}}) {
    model->set_matmul_dtype(dtype, heads);
    for (const auto& p : model->named_parameters(true))
      EXPECT_EQ(p.value().scalar_type(), expected_dtype(p.key(), dtype, heads)) << p.key();
  }
  model->set_matmul_dtype(torch::kBFloat16, true);
  int bf16 = 0, head_bf16 = 0;
  std::vector<std::string> names_after;
  for (const auto& p : model->named_parameters(true)) {
    const std::string& name = p.key();
    names_after.push_back(name);
    EXPECT_EQ(p.value().scalar_type(), expected_dtype(name, torch::kBFloat16, true)) << name;
    if (p.value().scalar_type() == torch::kBFloat16) {
      ++bf16;
      head_bf16 += name.rfind("downstream_head", 0) == 0;
    } else if (p.value().dim() >= 2) {  // a float32 product: the embeddings only
      EXPECT_TRUE(name == "patch_embed.proj.weight" || name == "decoder_embed.weight" ||
                  name == "mask_token")
          << name;
    }
  }
  EXPECT_EQ(names_after, names_before);
  // Weight and bias of qkv, proj, fc1, fc2 per encoder block, and of projq, projk, projv and
  // the cross proj too per decoder block; every weight and bias of both heads.
  EXPECT_EQ(bf16 - head_bf16, 2 * 8 + 2 * 2 * 16);
  int head_params = 0;
  for (const auto& p : model->named_parameters(true))
    head_params += p.key().rfind("downstream_head", 0) == 0;
  EXPECT_EQ(head_bf16, head_params);
  const at::Tensor img = torch::rand({1, 3, 32, 48}, torch::requires_grad());
  PairOutput out = model->forward(img, img.flip(-1));
  EXPECT_EQ(out.view1.pts3d.scalar_type(), torch::kFloat32);
  EXPECT_EQ(out.view2.conf.scalar_type(), torch::kFloat32);
  EXPECT_EQ(out.view1.raw.scalar_type(), torch::kFloat32);
  (out.view1.pts3d.abs().sum() + out.view2.pts3d.abs().sum()).backward();
  ASSERT_TRUE(img.grad().defined());
  EXPECT_EQ(img.grad().scalar_type(), torch::kFloat32);
  EXPECT_TRUE(torch::isfinite(img.grad()).all().item<bool>());
  model->set_matmul_dtype(torch::kFloat32);
  for (const auto& p : model->parameters()) EXPECT_EQ(p.scalar_type(), torch::kFloat32);
}

INSTANTIATE_TEST_SUITE_P(HeadTypes, MixedPrecisionHeads, ::testing::Values("linear", "dpt"));

// Per-pixel |X - X_ref| / |X_ref| of [B, H, W, 3] pointmaps, flattened.
at::Tensor RelativeErrors(const at::Tensor& x, const at::Tensor& ref) {
  const at::Tensor r64 = ref.to(torch::kFloat64);
  return ((x.to(torch::kFloat64) - r64).norm(2, -1) / r64.norm(2, -1)).flatten();
}

// {median, 99th percentile}
std::pair<double, double> Quantiles(const at::Tensor& values) {
  const at::Tensor sorted = std::get<0>(values.sort());
  const int64_t n = sorted.numel();
  return {sorted[n / 2].item<double>(), sorted[n * 99 / 100].item<double>()};
}

struct Bf16Errors {
  double median, p99, floor_median, floor_p99;
};

// bf16 against fp32 pointmaps of the model_small fixture over its six pointmaps, and the floor
// of any bf16 path: the same weights rounded to bf16, all arithmetic in float32.
Bf16Errors Bf16ErrorsOfModelSmall(bool heads) {
  const std::string dir = testing::FixturesDir() + "/model_small";
  Dust3r fp32 = LoadModel(dir), bf16 = LoadModel(dir), rounded = LoadModel(dir);
  bf16->set_matmul_dtype(torch::kBFloat16, heads);
  rounded->set_matmul_dtype(torch::kBFloat16, heads);
  rounded->set_matmul_dtype(torch::kFloat32);
  const io::TensorFile pairs = io::LoadSafetensors(dir + "/pairs.safetensors");
  torch::NoGradGuard no_grad;
  std::vector<at::Tensor> mixed_errors, floor_errors;
  for (const std::string c : {"case_a", "case_b", "case_c"}) {
    const at::Tensor img1 = pairs.at(c + ".img1"), img2 = pairs.at(c + ".img2");
    const PairOutput ref = fp32->forward(img1, img2), mixed = bf16->forward(img1, img2),
                     floor = rounded->forward(img1, img2);
    for (int view = 1; view <= 2; ++view) {
      auto pts = [view](const PairOutput& o) { return view == 1 ? o.view1.pts3d : o.view2.pts3d; };
      mixed_errors.push_back(RelativeErrors(pts(mixed), pts(ref)));
      floor_errors.push_back(RelativeErrors(pts(floor), pts(ref)));
      const auto [median, p99] = Quantiles(mixed_errors.back());
      const auto [floor_median, floor_p99] = Quantiles(floor_errors.back());
      std::cout << "[bf16] " << c << " view " << view << ": median " << 100 * median << " %, p99 "
                << 100 * p99 << " % (weights rounded only: " << 100 * floor_median << " %, "
                << 100 * floor_p99 << " %)\n";
    }
  }
  const auto [median, p99] = Quantiles(torch::cat(mixed_errors));
  const auto [floor_median, floor_p99] = Quantiles(torch::cat(floor_errors));
  std::cout << "[bf16] all" << (heads ? ", heads in bf16" : "") << ": median " << 100 * median
            << " %, p99 " << 100 * p99 << " % (weights rounded only: " << 100 * floor_median
            << " %, " << 100 * floor_p99 << " %)\n";
  return {median, p99, floor_median, floor_p99};
}

// Issue 12's bound on bf16 against fp32 pointmaps (median 1 %, p99 5 %). The weight-rounding
// floor (on case_b's first view its p99 alone is above 5 %) leaves little room; the
// mixed-precision arithmetic must add little to it.
TEST(MixedPrecision, Bf16PointmapsOfModelSmallStayNearTheWeightRoundingFloor) {
  TEST3R_REQUIRE_FIXTURES();
  const Bf16Errors e = Bf16ErrorsOfModelSmall(false);
  EXPECT_LE(e.median, 0.01);
  EXPECT_LE(e.p99, 0.05);
  EXPECT_LE(e.median, 1.5 * e.floor_median);
  EXPECT_LE(e.p99, 1.5 * e.floor_p99);
}

// bf16-all: the DPT heads in bf16 too. Their rounded weights alone raise this sensitive
// network's floor to a median of 0.81 % (blocks only: 0.62 %), and the pooled median (1.14 %)
// is above issue 12's 1 %: the reason bf16-all is not the default (docs/performance.md). The
// p99 bound holds, and the arithmetic stays within twice the floor.
TEST(MixedPrecision, Bf16HeadsOfModelSmallStayWithinTwiceTheirWeightRoundingFloor) {
  TEST3R_REQUIRE_FIXTURES();
  const Bf16Errors e = Bf16ErrorsOfModelSmall(true);
  EXPECT_LE(e.p99, 0.05);
  EXPECT_LE(e.median, 2 * e.floor_median);
  EXPECT_LE(e.p99, 2 * e.floor_p99);
}

}  // namespace
}  // namespace test3r::model
