#include "test3r/model/config.h"

#include <gtest/gtest.h>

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

TEST(ModelConfig, JsonRoundTrip) {
  ModelConfig c = ModelConfig::FromJson(
      {{"pos_embed", "RoPE100"}, {"enc_depth", 5}, {"conf_mode", nullptr}}, "c");
  ModelConfig d = ModelConfig::FromJson(c.ToJson(), "d");
  EXPECT_EQ(d.enc_depth, 5);
  EXPECT_FALSE(d.has_conf());
}

}  // namespace
}  // namespace test3r::model
