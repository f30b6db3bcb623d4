#include "test3r/model/flops.h"

#include <gtest/gtest.h>

namespace test3r::model {
namespace {

ModelConfig Large512Dpt() {
  return ModelConfig::FromJson({{"output_mode", "pts3d"},
                                {"head_type", "dpt"},
                                {"enc_embed_dim", 1024},
                                {"enc_depth", 24},
                                {"enc_num_heads", 16},
                                {"dec_embed_dim", 768},
                                {"dec_depth", 12},
                                {"dec_num_heads", 12},
                                {"img_size", {512, 512}},
                                {"pos_embed", "RoPE100"},
                                {"landscape_only", false}},
                               "test");
}

// Issue 23's goal: at least 95 % of the pair's products on bf16 operands (bf16-all). What stays
// float32 is the patch embedding (768 inputs per patch) and decoder_embed of both views; with
// plain bf16 the heads too.
TEST(Flops, Bf16CoversAllButTheEmbeddingsOfThe512DptPair) {
  const ModelConfig c = Large512Dpt();
  for (const auto& [h, w] : {std::pair<int64_t, int64_t>{384, 512}, {224, 224}}) {
    const double pair = PairFlops(c, h, w);
    EXPECT_DOUBLE_EQ(pair,
                     2 * EncoderFlops(c, h, w) + DecoderFlops(c, h, w) + 2 * HeadFlops(c, h, w));
    const double n = (h / 16) * (w / 16);
    const double embeddings = 2 * (2 * n * 3 * 16 * 16 * 1024) + 2 * (2 * n * 1024 * 768);
    const Bf16FlopShares s = Bf16PairFlopShares(c, h, w, true);
    EXPECT_NEAR(s.float32() * pair, embeddings, 1e-6 * pair) << h << "x" << w;
    EXPECT_GE(s.bf16, 0.95) << h << "x" << w;
    EXPECT_GT(s.attention, 0.0);
    EXPECT_LT(s.attention, s.bf16);
    const Bf16FlopShares blocks = Bf16PairFlopShares(c, h, w, false);
    EXPECT_NEAR(blocks.float32() * pair, embeddings + 2 * HeadFlops(c, h, w), 1e-6 * pair);
    EXPECT_DOUBLE_EQ(blocks.attention, s.attention);
  }
  // The heads are a fifth of the pair at 512x384.
  EXPECT_NEAR(2 * HeadFlops(c, 384, 512) / PairFlops(c, 384, 512), 0.2, 0.02);
}

}  // namespace
}  // namespace test3r::model
