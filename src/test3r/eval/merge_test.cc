#include "test3r/eval/merge.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>

#include "test3r/synth/synth.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::eval {
namespace {

class Merge : public ::testing::Test {
 protected:
  void SetUp() override {
    at::set_num_threads(1);  // Open3D's multi-threaded ICP is not bit-reproducible
    dir_ = test3r::testing::MakeTempDir("eval_merge");
    synth::SynthOptions s;
    s.scenes = 3;
    s.views = 2;
    s.width = 64;
    s.height = 48;
    s.seed = 7;
    synth::WriteDataset(s, dir_ + "/data");
    options_.dataset = DatasetKind::kSynthetic;
    options_.data.root = dir_ + "/data";
    options_.data.size = 64;
    options_.data.patch_size = 16;
    options_.method = "stub";
    dataset_ = Dataset::Open(options_.dataset, options_.data);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // The ground truth as the reconstruction, except scene 2, which fails.
  std::string Run(const std::string& out, const std::string& shard, int niter = 1) {
    EvalOptions o = options_;
    o.out_dir = dir_ + "/" + out;
    o.shard = ParseShard(shard);
    o.settings["align.niter"] = niter;
    RunEvaluation(o, [&](std::vector<image::Image>, const SceneContext& ctx) {
      if (ctx.index == 2) throw Error("no luck");
      const EvalScene truth = dataset_->Load(ctx.index);
      align::Scene scene;
      std::vector<at::Tensor> poses;
      for (size_t i = 0; i < truth.images.size(); ++i) {
        std::vector<float> world;
        std::vector<uint8_t> valid;
        DepthToWorld(truth.depths[i], truth.intrinsics[i], truth.poses[i], &world, &valid);
        scene.pts3d.push_back(
            torch::from_blob(world.data(), {truth.depths[i].rows, truth.depths[i].cols, 3})
                .clone());
        poses.push_back(
            torch::from_blob(const_cast<double*>(truth.poses[i].data()), {4, 4}, torch::kFloat64)
                .clone());
      }
      scene.poses_c2w = torch::stack(poses);
      return scene;
    });
    return dir_ + "/" + out;
  }

  std::string MergeError(const std::vector<std::string>& shards, const std::string& out) {
    try {
      MergeShards(shards, dir_ + "/" + out);
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
      EXPECT_FALSE(fs::exists(dir_ + "/" + out + "/synthetic/summary.json"));
      return e.what();
    }
    ADD_FAILURE() << "merged";
    return "";
  }

  std::string dir_;
  EvalOptions options_;
  std::unique_ptr<Dataset> dataset_;
};

TEST_F(Merge, ShardsMergeIntoTheOutputsOfTheWholeRun) {
  const std::string whole = Run("whole", "0/1");
  const std::string a = Run("a", "0/2"), b = Run("b", "1/2");
  EXPECT_TRUE(fs::exists(a + "/synthetic/scenes/scene_002_seq-01.json"));
  EXPECT_FALSE(fs::exists(a + "/synthetic/scenes/scene_001_seq-01.json"));
  // Each shard's Test3R consistency rows (as model_eval writes them) are joined in scene order.
  const std::string header = "scene,triplets,consistency_before,consistency_after,seconds\n";
  WriteFileAtomic(a + "/synthetic/ttt.csv", header + "scene_000/seq-01,8,0.3,0.1,1\n");
  WriteFileAtomic(b + "/synthetic/ttt.csv", header + "scene_001/seq-01,8,0.4,0.2,1\n");
  const std::vector<EvalSummary> merged = MergeShards({b, a}, dir_ + "/merged");
  EXPECT_EQ(ReadFile(dir_ + "/merged/synthetic/ttt.csv"),
            header + "scene_000/seq-01,8,0.3,0.1,1\nscene_001/seq-01,8,0.4,0.2,1\n");
  ASSERT_EQ(merged.size(), 1u);
  EXPECT_EQ(merged[0].succeeded, 2);
  for (const std::string file : {"summary.json", "results.csv", "table.txt", "run.json",
                                 "scenes/scene_001_seq-01.json", "scenes/scene_002_seq-01.json"}) {
    EXPECT_EQ(ReadFile(dir_ + "/merged/synthetic/" + file), ReadFile(whole + "/synthetic/" + file))
        << file;
  }
  // A <dataset> folder works as well as the --out above it.
  MergeShards({a + "/synthetic", b}, dir_ + "/merged2");
  EXPECT_EQ(ReadFile(dir_ + "/merged2/synthetic/results.csv"),
            ReadFile(whole + "/synthetic/results.csv"));
}

TEST_F(Merge, RefusesMissingOverlappingOrMismatchedShards) {
  const std::string a = Run("a", "0/2"), b = Run("b", "1/2");
  EXPECT_NE(MergeError({a}, "m").find("scene scene_001/seq-01 is in none of the 1 shard dirs"),
            std::string::npos);
  EXPECT_NE(MergeError({a, b, a}, "m").find(a + ": scene scene_000/seq-01 is also in " + a),
            std::string::npos);
  const std::string whole = Run("whole", "0/1");
  EXPECT_NE(MergeError({a, b, whole}, "m").find(whole + ": scene scene_000/seq-01 is also in"),
            std::string::npos);
  const std::string other = Run("other", "1/2", 2);
  EXPECT_NE(
      MergeError({a, other}, "m").find(other + ": other settings than " + a + " (align.niter)"),
      std::string::npos);
  fs::remove(b + "/synthetic/scenes/scene_001_seq-01.json");
  EXPECT_NE(MergeError({a, b}, "m").find(b + ": no result for scene scene_001/seq-01"),
            std::string::npos);
  WriteFileAtomic(b + "/synthetic/scenes/scene_001_seq-01.json", "{\"dataset\": \"synth");
  EXPECT_NE(MergeError({a, b}, "m").find("scene_001_seq-01.json: incomplete or not JSON"),
            std::string::npos);
  EXPECT_NE(MergeError({a, dir_ + "/data"}, "m").find(dir_ + "/data: no eval results"),
            std::string::npos);
  const std::string before = ReadFile(a + "/synthetic/results.csv");
  try {
    MergeShards({a, b}, a);
    ADD_FAILURE() << "merged into a shard";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(a + ": is the shard dir " + a), std::string::npos);
  }
  EXPECT_EQ(ReadFile(a + "/synthetic/results.csv"), before);
}

}  // namespace
}  // namespace test3r::eval
