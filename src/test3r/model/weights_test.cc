// Checkpoint reading beyond the network's parity (dust3r_test.cc): the official .pth's model
// string against the fixture's config.json.

#include "test3r/model/weights.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <set>
#include <string>

#include "test3r/io/json.h"
#include "test3r/io/pth.h"
#include "test3r/model/model_testing.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace test3r::model {
namespace {

// --pretrained: a linear-head model's backbone under a fresh DPT head; the head stays as it was.
TEST(LoadMatchingWeights, CopiesTheBackboneAndKeepsTheNewHead) {
  Dust3r linear = RandomModel(TinyTestConfig(2, 2), 1);
  const std::string dir = test3r::testing::MakeTempDir("pretrained");
  SaveModel(linear, dir);
  Dust3r dpt = RandomModel(TinyTestConfig(2, 2, "dpt"), 2);
  std::map<std::string, at::Tensor> before;
  for (const auto& p : dpt->named_parameters(true)) before[p.key()] = p.value().clone();
  const std::vector<std::string> kept = LoadMatchingWeights(dpt, dir);
  const auto source = linear->named_parameters(true);
  size_t copied = 0;
  for (const auto& p : dpt->named_parameters(true)) {
    const bool is_head = p.key().rfind("downstream_head", 0) == 0;
    const bool was_kept = std::find(kept.begin(), kept.end(), p.key()) != kept.end();
    EXPECT_EQ(was_kept, is_head) << p.key();
    if (is_head) {
      EXPECT_TRUE(torch::equal(p.value(), before[p.key()])) << p.key();
    } else {
      EXPECT_TRUE(torch::equal(p.value(), source[p.key()])) << p.key();
      ++copied;
    }
  }
  EXPECT_GT(copied, 10u);
  // Nothing in common: an error naming the file.
  Dust3r other = RandomModel(ModelConfig::FromJson({{"enc_embed_dim", 48},
                                                    {"enc_depth", 1},
                                                    {"enc_num_heads", 2},
                                                    {"dec_embed_dim", 24},
                                                    {"dec_depth", 1},
                                                    {"dec_num_heads", 2},
                                                    {"patch_size", 8},
                                                    {"pos_embed", "RoPE100"}},
                                                   "test"));
  try {
    LoadMatchingWeights(other, dir);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("model.safetensors: no tensor matches"), std::string::npos)
        << e.what();
  }
}

// upstream load_model()'s rewrite of args.model gives the keys of the Hugging Face config.json.
TEST(PthFixture, ModelStringGivesTheConfigJson) {
  TEST3R_REQUIRE_FIXTURES();
  const std::string dir = test3r::testing::FixturesDir() + "/model_small";
  const io::PthCheckpoint ck = io::LoadPth(dir + "/checkpoint.pth");
  EXPECT_NE(ck.model_string.find("ManyAR_PatchEmbed"), std::string::npos);
  EXPECT_EQ(ck.model_string.find("landscape_only"), std::string::npos);
  const nlohmann::json config = ModelConfigFromPthArgs(ck.model_string);
  const nlohmann::json hf = io::ReadJsonFile(dir + "/config.json");
  EXPECT_EQ(config["patch_embed_cls"], "PatchEmbedDust3R");
  EXPECT_EQ(config["landscape_only"], false);
  EXPECT_EQ(config.size(), 14u) << config.dump();
  for (const auto& [key, value] : config.items()) {
    ASSERT_TRUE(hf.contains(key)) << key;
    EXPECT_EQ(value, hf[key]) << key << ": " << value.dump() << " vs " << hf[key].dump();
  }
  // config.json keys the string does not give are upstream defaults (the config reader's own).
  std::set<std::string> missing;
  for (const auto& [key, value] : hf.items()) {
    if (!config.contains(key)) missing.insert(key);
  }
  EXPECT_EQ(missing, (std::set<std::string>{"dpt_head_dims", "freeze", "mlp_ratio", "patch_size"}));
}

}  // namespace
}  // namespace test3r::model
