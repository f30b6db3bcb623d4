// The encoder cache: each image encoded once per pass, the same predictions as upstream's
// per-pair forward, batching, mixed sizes and the duplicated single image.

#include "test3r/recon/inference.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdlib>

#include "test3r/align/scene_graph.h"
#include "test3r/model/weights.h"
#include "test3r/util/error.h"

namespace test3r::recon {
namespace {

std::string SmallConfig() {
  const char* src = std::getenv("TEST3R_SOURCE_DIR");
  return std::string(src ? src : ".") + "/configs/small_random.json";
}

class Inference : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    at::set_num_threads(1);
    net_ = new model::Dust3r(model::RandomModel(model::ReadConfigFile(SmallConfig()), 1));
    (*net_)->eval();
  }
  static void TearDownTestSuite() {
    delete net_;
    net_ = nullptr;
  }
  static model::Dust3r& net() { return *net_; }
  static std::vector<at::Tensor> Images(int n, int64_t h, int64_t w, uint64_t seed = 0) {
    auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
    std::vector<at::Tensor> out;
    for (int i = 0; i < n; ++i) out.push_back(torch::rand({1, 3, h, w}, gen) * 2 - 1);
    return out;
  }
  static double MaxRel(const align::PairPredictions& a, const align::PairPredictions& b) {
    double worst = 0;
    for (size_t e = 0; e < a.edges.size(); ++e) {
      for (auto [x, y] : {std::pair{a.pts3d_i[e], b.pts3d_i[e]},
                          {a.pts3d_j[e], b.pts3d_j[e]},
                          {a.conf_i[e], b.conf_i[e]},
                          {a.conf_j[e], b.conf_j[e]}}) {
        EXPECT_EQ(x.sizes(), y.sizes());
        worst = std::max(worst, ((x - y).abs().max() / y.abs().max()).item<double>());
      }
    }
    return worst;
  }
  static model::Dust3r* net_;
};
model::Dust3r* Inference::net_ = nullptr;

TEST_F(Inference, EncodesEachImageOnceAndMatchesPerPairForward) {
  const auto images = Images(4, 32, 48);
  const auto edges = align::MakePairs(4, "complete");
  ASSERT_EQ(edges.size(), 12u);
  InferenceStats cached, naive;
  int calls = 0, last = 0;
  const auto pc = InferPairs(net(), images, edges, {}, &cached, [&](int done, int total) {
    ++calls;
    last = done;
    EXPECT_EQ(total, 12);
  });
  const auto pn = InferPairsNaive(net(), images, edges, {}, &naive);
  EXPECT_EQ(cached.images_encoded, 4);
  EXPECT_EQ(cached.encoder_batches, 1);
  EXPECT_EQ(cached.pairs_decoded, 12);
  EXPECT_EQ(cached.decoder_batches, 2);  // batch size 8
  EXPECT_EQ(naive.images_encoded, 24);
  EXPECT_EQ(calls, 2);
  EXPECT_EQ(last, 12);
  ASSERT_EQ(pc.edges, edges);
  EXPECT_EQ(pc.pts3d_i[0].sizes(), (std::vector<int64_t>{32, 48, 3}));
  EXPECT_EQ(pc.conf_j[0].sizes(), (std::vector<int64_t>{32, 48}));
  EXPECT_LT(MaxRel(pc, pn), 1e-4);
  // Batching does not change the result.
  InferenceOptions one;
  one.batch_size = 1;
  InferenceStats single;
  const auto p1 = InferPairs(net(), images, edges, one, &single);
  EXPECT_EQ(single.decoder_batches, 12);
  EXPECT_EQ(single.encoder_batches, 2);  // encoder batches hold 2 x batch_size images
  EXPECT_LT(MaxRel(p1, pc), 1e-4);
}

TEST_F(Inference, MixedSizesRunOnePairAtATime) {
  auto images = Images(2, 32, 48);
  const auto portrait = Images(1, 48, 32, 7);
  images.push_back(portrait[0]);
  const auto edges = align::MakePairs(3, "complete");
  InferenceStats st;
  const auto p = InferPairs(net(), images, edges, {}, &st);
  EXPECT_EQ(st.images_encoded, 3);
  EXPECT_EQ(st.encoder_batches, 2);  // one per size
  EXPECT_EQ(st.decoder_batches, static_cast<int>(edges.size()));
  for (size_t e = 0; e < edges.size(); ++e) {
    EXPECT_EQ(p.pts3d_i[e].size(0), images[edges[e].first].size(2));
    EXPECT_EQ(p.pts3d_j[e].size(1), images[edges[e].second].size(3));
  }
  EXPECT_LT(MaxRel(p, InferPairsNaive(net(), images, edges)), 1e-4);
}

TEST_F(Inference, DuplicatedImageIsEncodedOnce) {
  const auto one = Images(1, 32, 32);
  const std::vector<at::Tensor> images = {one[0], one[0]};
  InferenceStats st;
  const auto p = InferPairs(net(), images, align::MakePairs(2), {}, &st);
  EXPECT_EQ(st.images_encoded, 1);
  ASSERT_EQ(p.edges.size(), 2u);
  // Same image on both sides: both directions predict the same view-1 points.
  EXPECT_LT((p.pts3d_i[0] - p.pts3d_i[1]).abs().max().item<double>(), 1e-5);
}

TEST_F(Inference, BadInputsFail) {
  const auto images = Images(2, 32, 32);
  EXPECT_THROW(InferPairs(net(), images, {{0, 2}}), Error);
  EXPECT_THROW(InferPairs(net(), {}, {}), Error);
  InferenceOptions zero;
  zero.batch_size = 0;
  EXPECT_THROW(InferPairs(net(), images, {{0, 1}}, zero), Error);
  EXPECT_THROW(InferPairs(net(), Images(2, 30, 32), {{0, 1}}), Error);  // not patch multiples
}

}  // namespace
}  // namespace test3r::recon
