#include "test3r/model/config.h"

#include <gtest/gtest.h>

#include <limits>

#include "test3r/util/error.h"

namespace test3r::model {
namespace {

std::string ErrorOf(const nlohmann::json& j) {
  try {
    ModelConfig::FromJson(j, "cfg.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(ModelConfig, UpstreamDefaultsAndDptHooks) {
  ModelConfig c = ModelConfig::FromJson(
      {{"pos_embed", "RoPE100"}, {"head_type", "dpt"}, {"dec_depth", 12}}, "c");
  EXPECT_EQ(c.enc_embed_dim, 768);
  EXPECT_EQ(c.rope_freq(), 100.0);
  EXPECT_EQ(c.dpt.hooks, (std::array<int, 4>{0, 6, 9, 12}));
  EXPECT_EQ(c.dpt.dim_tokens, (std::array<int, 4>{768, 512, 512, 512}));
  EXPECT_TRUE(c.landscape_only);  // upstream's class default; configs of released models say false
}

TEST(ModelConfig, MastrLayout) {
  ModelConfig c = ModelConfig::FromJson({{"pos_embed", "RoPE100"},
                                         {"head_type", "catmlp+dpt"},
                                         {"output_mode", "pts3d+desc24"},
                                         {"two_confs", true}},
                                        "c");
  EXPECT_EQ(c.local_feat_dim, 24);
  EXPECT_TRUE(c.two_confs);
}

TEST(ModelConfig, RejectsWhatItCannotRun) {
  EXPECT_NE(ErrorOf({{"pos_embed", "cosine"}}).find("pos_embed 'cosine'"), std::string::npos);
  EXPECT_NE(ErrorOf({{"pos_embed", "RoPE100"}, {"head_type", "conv"}}).find("head_type 'conv'"),
            std::string::npos);
  EXPECT_NE(ErrorOf({{"pos_embed", "RoPE100"}, {"enc_depth", "x"}}).find("'enc_depth'"),
            std::string::npos);
  EXPECT_NE(ErrorOf({{"pos_embed", "RoPE100"}, {"enc_embed_dim", 100}, {"enc_num_heads", 3}})
                .find("enc_embed_dim 100"),
            std::string::npos);
  EXPECT_NE(ErrorOf({{"pos_embed", "RoPE100"}, {"depth_mode", {"exp", 0}}}).find("depth_mode"),
            std::string::npos);
  EXPECT_NE(ErrorOf(nlohmann::json::array()).find("cfg.json"), std::string::npos);
}

// Inputs the config fuzzer (fuzz/config_fuzz.cc) found: each was an uncaught std:: exception or
// undefined behaviour (signed overflow, an out-of-range float-to-int cast) instead of an Error.
TEST(ModelConfig, FuzzerFindingsAreOneLineErrors) {
  const nlohmann::json rope = {{"pos_embed", "RoPE100"}};
  auto with = [&](const char* key, const nlohmann::json& value) {
    nlohmann::json j = rope;
    j[key] = value;
    return ErrorOf(j);
  };
  EXPECT_NE(with("pos_embed", "RoPE").find("RoPE frequency"), std::string::npos);
  EXPECT_NE(with("pos_embed", "RoPE100abc").find("RoPE frequency"), std::string::npos);
  EXPECT_NE(with("pos_embed", "RoPE1e999").find("RoPE frequency"), std::string::npos);
  nlohmann::json desc = {{"pos_embed", "RoPE100"}, {"head_type", "catmlp+dpt"}};
  for (const char* mode : {"pts3d+desc", "pts3d+desc-5", "pts3d+desc99999999999", "pts3d+desc2x"}) {
    desc["output_mode"] = mode;
    EXPECT_NE(ErrorOf(desc).find("pts3d+desc<positive dim>"), std::string::npos) << mode;
  }
  EXPECT_NE(with("enc_depth", 1e30).find("'enc_depth' must be an integer"), std::string::npos);
  EXPECT_NE(with("enc_depth", 2.5).find("'enc_depth'"), std::string::npos);
  EXPECT_NE(with("enc_depth", 4294967320ULL).find("'enc_depth'"), std::string::npos);
  EXPECT_EQ(with("enc_depth", 24.0), "");  // an integral float is still accepted
  EXPECT_NE(with("img_size", {"a", 2}).find("'img_size'"), std::string::npos);
  EXPECT_NE(with("img_size", 1e30).find("'img_size'"), std::string::npos);
  EXPECT_NE(with("patch_size", 1 << 30).find("patch_size"), std::string::npos);
  // The model's own input must split into patches (a config trained at 128x96 with patch 12).
  EXPECT_NE(
      with("patch_size", 12).find("img_size 224x224 is not a positive multiple of patch_size 12"),
      std::string::npos);
  for (double ratio : {1e300, -1.0, 0.0, std::numeric_limits<double>::quiet_NaN(), 1e-9})
    EXPECT_NE(with("mlp_ratio", ratio).find("mlp_ratio"), std::string::npos) << ratio;
  // dec_depth * 3 overflowed an int in the DPT hooks (a fuzzer finding); depths are now bounded
  // (and the hooks computed in 64 bits).
  EXPECT_NE(with("dec_depth", std::numeric_limits<int>::max())
                .find("dec_depth 2147483647 must be in [1, 128]"),
            std::string::npos);
  EXPECT_NE(with("enc_depth", 100000).find("enc_depth 100000 must be in [1, 128]"),
            std::string::npos);
}

TEST(ModelConfig, JsonRoundTrip) {
  ModelConfig c = ModelConfig::FromJson(
      {{"pos_embed", "RoPE100"}, {"enc_depth", 5}, {"conf_mode", nullptr}}, "c");
  ModelConfig d = ModelConfig::FromJson(c.ToJson(), "d");
  EXPECT_EQ(d.enc_depth, 5);
  EXPECT_FALSE(d.has_conf());
}

TEST(ModelConfig, InputSizeFollowsTheModel) {
  ModelConfig small = ModelConfig::FromJson(
      {{"pos_embed", "RoPE100"}, {"img_size", {96, 128}}, {"patch_size", 8}}, "c");
  EXPECT_EQ(small.Input().size, 128);  // the long side of img_size
  EXPECT_EQ(small.Input().patch_size, 8);
  EXPECT_FALSE(small.Input().square_crop());
  EXPECT_EQ(small.Input(224).size, 224);
  EXPECT_TRUE(small.Input(224).square_crop());
  EXPECT_EQ(small.Input(40).size, 40);  // any multiple of the patch from 4 patches
  EXPECT_EQ(small.Input(2048).size, 2048);
  for (int bad : {28, 36, 2056, -16}) {
    try {
      small.Input(bad);
      ADD_FAILURE() << bad;
    } catch (const OptionError& e) {
      EXPECT_EQ(e.option(), "size");
      EXPECT_NE(std::string(e.what()).find("size " + std::to_string(bad) + ": "), std::string::npos)
          << e.what();
      EXPECT_NE(e.Message("--size").find("--size " + std::to_string(bad)), std::string::npos);
    }
  }
  ModelConfig square = ModelConfig::FromJson({{"pos_embed", "RoPE100"}, {"img_size", 224}}, "c");
  EXPECT_TRUE(square.Input().square_crop());
  ModelConfig large = ModelConfig::FromJson({{"pos_embed", "RoPE100"}, {"img_size", 512}}, "c");
  EXPECT_EQ(large.Input().size, 512);
  EXPECT_EQ(large.Input().patch_size, 16);
}

const char* kDust3rLarge =
    "AsymmetricCroCo3DStereo(pos_embed='RoPE100', patch_embed_cls='ManyAR_PatchEmbed', "
    "img_size=(512, 512), head_type='dpt', output_mode='pts3d', depth_mode=('exp', -inf, inf), "
    "conf_mode=('exp', 1, inf), enc_embed_dim=1024, enc_depth=24, enc_num_heads=16, "
    "dec_embed_dim=768, dec_depth=12, dec_num_heads=12)";

TEST(PthModelString, UpstreamLoadModelRewrite) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const nlohmann::json c = ModelConfigFromPthArgs(kDust3rLarge);
  EXPECT_EQ(c["patch_embed_cls"], "PatchEmbedDust3R");
  EXPECT_EQ(c["landscape_only"], false);
  EXPECT_EQ(c["enc_embed_dim"], 1024);
  EXPECT_EQ(c["depth_mode"], nlohmann::json({"exp", -kInf, kInf}));
  EXPECT_EQ(c.size(), 14u);  // the 13 keywords + landscape_only
  EXPECT_EQ(ModelConfigFromPthArgs("AsymmetricCroCo3DStereo(landscape_only=True)"),
            nlohmann::json({{"landscape_only", false}}));
  EXPECT_EQ(ModelConfigFromPthArgs("AsymmetricCroCo3DStereo(landscape_only=False)"),
            nlohmann::json({{"landscape_only", false}}));
  const nlohmann::json mast3r = ModelConfigFromPthArgs(
      "AsymmetricMASt3R(patch_embed_cls='ManyAR_PatchEmbed', landscape_only=True, "
      "head_type='catmlp+dpt', output_mode='pts3d+desc24')");
  EXPECT_EQ(mast3r["landscape_only"], false);
  EXPECT_EQ(mast3r["patch_embed_cls"], "PatchEmbedDust3R");
  EXPECT_THROW(ModelConfigFromPthArgs(""), Error);
  try {
    ModelConfigFromPthArgs("CroCoNet(enc_depth=2)");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("unsupported model class 'CroCoNet'"), std::string::npos);
  }
}

}  // namespace
}  // namespace test3r::model
