// Checkpoint reading beyond the network's parity (dust3r_test.cc): the official .pth's model
// string against the fixture's config.json.

#include "test3r/model/weights.h"

#include <gtest/gtest.h>

#include <set>
#include <string>

#include "test3r/io/json.h"
#include "test3r/io/pth.h"
#include "test3r/util/testing.h"

namespace test3r::model {
namespace {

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
