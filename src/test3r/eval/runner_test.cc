#include "test3r/eval/runner.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <filesystem>

#include "test3r/eval/datasets_testing.h"
#include "test3r/eval/model_eval.h"
#include "test3r/io/json.h"
#include "test3r/model/weights.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/synth/synth.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::eval {
namespace {

class TempDir {
 public:
  TempDir() : path(test3r::testing::MakeTempDir("eval_run")) {}
  ~TempDir() { fs::remove_all(path); }
  std::string path;
};

std::string WriteSynthetic(const std::string& dir) {
  synth::SynthOptions o;
  o.scenes = 2;
  o.views = 3;
  o.width = 64;
  o.height = 48;
  o.seed = 3;
  synth::WriteDataset(o, dir);
  return dir;
}

at::Tensor PoseTensor(const Pose& p) {
  return torch::from_blob(const_cast<double*>(p.data()), {4, 4}, torch::kFloat64)
      .to(torch::kFloat32);
}

// A "reconstruction" that is the ground truth under a similarity (scale, rotation, shift): the
// metrics must not see it.
class GroundTruthStub {
 public:
  explicit GroundTruthStub(const Dataset& dataset) : dataset_(dataset) {}

  align::Scene operator()(const SceneContext& ctx) const {
    const EvalScene truth = dataset_.Load(ctx.index);
    const double s = 0.37, c = std::cos(0.4), n = std::sin(0.4);
    const Pose sim = {s * c, 0, s * n, 1.5, 0, s, 0, -2, -s * n, 0, s * c, 0.25, 0, 0, 0, 1};
    const Pose rot = {c, 0, n, 1.5, 0, 1, 0, -2, -n, 0, c, 0.25, 0, 0, 0, 1};
    align::Scene scene;
    std::vector<at::Tensor> poses;
    for (size_t i = 0; i < truth.images.size(); ++i) {
      std::vector<float> world;
      std::vector<uint8_t> valid;
      DepthToWorld(truth.depths[i], truth.intrinsics[i], truth.poses[i], &world, &valid);
      at::Tensor pts = torch::empty({truth.depths[i].rows, truth.depths[i].cols, 3});
      float* p = pts.data_ptr<float>();
      for (size_t k = 0; k < valid.size(); ++k) {
        const Point3 q = Transform(sim, {world[3 * k], world[3 * k + 1], world[3 * k + 2]});
        for (int a = 0; a < 3; ++a) p[3 * k + a] = static_cast<float>(q[a]);
      }
      scene.pts3d.push_back(pts);
      scene.depthmaps.push_back(
          torch::from_blob(truth.depths[i].data, {truth.depths[i].rows, truth.depths[i].cols})
              .clone() *
          s);
      // The camera moves rigidly with the scene; its translation follows the scaled points.
      Pose pose = truth.poses[i];
      const Point3 centre = Transform(sim, {pose[3], pose[7], pose[11]});
      Pose moved = rot;
      for (int r = 0; r < 3; ++r) {
        for (int k = 0; k < 3; ++k) {
          moved[4 * r + k] =
              rot[4 * r] * pose[k] + rot[4 * r + 1] * pose[4 + k] + rot[4 * r + 2] * pose[8 + k];
        }
        moved[4 * r + 3] = centre[r];
      }
      poses.push_back(PoseTensor(moved));
    }
    scene.poses_c2w = torch::stack(poses);
    return scene;
  }

 private:
  const Dataset& dataset_;
};

TEST(Runner, PerfectReconstructionScoresZeroAndAFailingSceneIsReported) {
  TempDir d;
  EvalOptions o;
  o.dataset = DatasetKind::kSynthetic;
  o.data.root = WriteSynthetic(d.path + "/data");
  o.data.size = 128;
  o.data.patch_size = 16;
  o.out_dir = d.path + "/out";
  o.method = "stub";
  const std::unique_ptr<Dataset> dataset = Dataset::Open(o.dataset, o.data);
  const GroundTruthStub stub(*dataset);
  std::vector<std::string> seen;
  const EvalSummary s = RunEvaluation(
      o,
      [&](std::vector<image::Image> images, const SceneContext& ctx) {
        EXPECT_EQ(images.size(), 3u);
        EXPECT_EQ(ctx.total, 2);
        if (ctx.index == 1) throw Error("stub failure on purpose");
        return stub(ctx);
      },
      [&](int, int total, const std::string& scene, const SceneResult* r) {
        EXPECT_EQ(total, 2);
        seen.push_back(scene + (r ? (r->ok ? " ok" : " failed") : ""));
      });
  EXPECT_EQ(seen, (std::vector<std::string>{"scene_000/seq-01", "scene_000/seq-01 ok",
                                            "scene_001/seq-01", "scene_001/seq-01 failed"}));
  ASSERT_EQ(s.scenes.size(), 2u);
  EXPECT_EQ(s.succeeded, 1);
  const ReconstructionMetrics& m = s.scenes[0].reconstruction;
  EXPECT_LT(m.acc, 1e-4);
  EXPECT_LT(m.comp_med, 1e-4);
  EXPECT_GT(m.nc, 0.999);
  EXPECT_EQ(s.scenes[1].error, "stub failure on purpose");
  EXPECT_DOUBLE_EQ(s.reconstruction.acc, m.acc);  // the mean over the scenes that succeeded
  // The depth maps are the ground truth times 0.37: per-view median scaling undoes it.
  const ViewDepthMetrics& depth = s.scenes[0].view_depth;
  EXPECT_LT(depth.abs_rel, 1e-6);
  EXPECT_DOUBLE_EQ(depth.delta_1_25, 1);
  EXPECT_DOUBLE_EQ(depth.tau_1_03, 1);
  EXPECT_EQ(depth.pixels, 3u * 128 * 96);
  EXPECT_DOUBLE_EQ(s.view_depth.abs_rel, depth.abs_rel);
  // A constant depth has no skill: it cannot score like the ground truth.
  const ViewDepthMetrics& constant = s.scenes[0].constant_depth;
  EXPECT_GT(constant.abs_rel, 0.01);
  EXPECT_LT(constant.delta_1_25, 1);
  EXPECT_DOUBLE_EQ(s.constant_depth.abs_rel, constant.abs_rel);

  const std::string table = FormatTable(s);
  EXPECT_NE(table.find("Synthetic (1/2 scenes)"), std::string::npos) << table;
  EXPECT_NE(table.find("Method          Mean    Med.    Mean    Med.    Mean    Med.    AbsRel  "
                       "d<1.25  d<1.03"),
            std::string::npos)
      << table;
  EXPECT_NE(table.find("stub            0.000   0.000   0.000   0.000   1.000   1.000   0.000   "
                       "1.000   1.000"),
            std::string::npos)
      << table;
  // The reference row leaves the six Table-1 columns empty.
  EXPECT_NE(table.find("constant depth  -" + std::string(47, ' ') + "0."), std::string::npos)
      << table;
  EXPECT_NE(table.find("failed: scene_001/seq-01: stub failure on purpose"), std::string::npos);
  const std::string csv = ReadFile(o.out_dir + "/synthetic/results.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 3);
  EXPECT_NE(csv.find("icp_fitness,depth_abs_rel,depth_delta_1_25,depth_tau_1_03,"
                     "constant_depth_abs_rel,constant_depth_delta_1_25,constant_depth_tau_1_03,"
                     "status\n"),
            std::string::npos)
      << csv;
  const std::string failed_row = csv.substr(csv.find("scene_001/seq-01,3,"));
  EXPECT_EQ(std::count(failed_row.begin(), failed_row.end(), ','),
            std::count(csv.begin(), csv.begin() + csv.find('\n'), ','))
      << csv;
  EXPECT_NE(csv.find("\"failed: stub failure on purpose\""), std::string::npos) << csv;
  EXPECT_NE(ReadFile(o.out_dir + "/synthetic/scenes/scene_000_seq-01.json")
                .find("\"constant_depth_delta_1_25\""),
            std::string::npos);
  EXPECT_NE(ReadFile(o.out_dir + "/synthetic/scenes/scene_001_seq-01.json").find("\"ok\": false"),
            std::string::npos);
  EXPECT_TRUE(fs::exists(o.out_dir + "/synthetic/table.txt"));
  const std::string summary = ReadFile(o.out_dir + "/synthetic/summary.json");
  EXPECT_NE(summary.find("\"succeeded\": 1"), std::string::npos);
  for (const char* key : {"\"nc_med\"", "\"depth_abs_rel\"", "\"depth_delta_1_25\"",
                          "\"depth_tau_1_03\"", "\"constant_depth_abs_rel\""}) {
    EXPECT_NE(summary.find(key), std::string::npos) << key << summary;
  }

  // Without depth maps, each view's depth is z of its points in its predicted camera.
  align::Scene no_depthmaps = stub({DatasetKind::kSynthetic, "", 0, 2});
  no_depthmaps.depthmaps.clear();
  const SceneResult from_points =
      ScoreScene(o.dataset, dataset->Load(0), no_depthmaps, EvalOptions());
  EXPECT_LT(from_points.view_depth.abs_rel, 1e-5);
  EXPECT_DOUBLE_EQ(from_points.view_depth.delta_1_25, 1);
}

TEST(Runner, DepthBenchmarkAlignsTheKeyViewByTheMedian) {
  TempDir d;
  testing::WriteDtu(d.path);
  // The second sample's ground truth at half the image's resolution (the value at each half-size
  // pixel's centre): it is compared through the original image's pixels.
  cv::Mat half(60, 80, CV_32FC1);
  for (int y = 0; y < 60; ++y) {
    for (int x = 0; x < 80; ++x) {
      half.at<float>(y, x) = static_cast<float>(testing::DtuDepthMm(2 * x + 0.5, 2 * y + 0.5));
    }
  }
  WriteFileAtomic(d.path + "/scan1/gt_depths/00000002.pfm", PfmBytes(half));
  EvalOptions o;
  o.dataset = DatasetKind::kDtu;
  o.data.root = d.path;
  o.data.size = 128;
  o.data.patch_size = 16;
  o.method = "stub";
  // The key view's ground truth sampled at the network pixels, times 3 (median alignment undoes
  // it); the other views get nothing useful.
  const EvalSummary s = RunEvaluation(o, [](std::vector<image::Image> images, const SceneContext&) {
    align::Scene scene;
    for (const image::Image& im : images) {
      at::Tensor depth = torch::full({im.height, im.width}, 7.0f);
      for (int r = 0; r < im.height; ++r) {
        for (int c = 0; c < im.width; ++c) {
          const int x = static_cast<int>(std::floor((c + 0.5 + im.crop_x) / im.scale_x));
          const int y = static_cast<int>(std::floor((r + 0.5 + im.crop_y) / im.scale_y));
          depth[r][c] = 3 * testing::DtuDepthMm(x, y) / 1000;
        }
      }
      scene.depthmaps.push_back(depth);
    }
    return scene;
  });
  ASSERT_EQ(s.succeeded, 2) << s.scenes[0].error;
  for (const SceneResult& r : s.scenes) {
    EXPECT_LT(r.depth.absrel, 0.2) << r.scene;  // nearest-neighbour resampling of a ramp
    EXPECT_GT(r.depth.inlier_ratio, 99.9) << r.scene;
    EXPECT_NEAR(r.depth.scale, 1.0 / 3, 1e-3);
  }
  EXPECT_EQ(s.scenes[0].depth.pixels, 160u * 120 - 1);  // all but the inf pixel
  EXPECT_EQ(s.scenes[1].depth.pixels, 80u * 60);
  const std::string table = FormatTable(s);
  EXPECT_NE(table.find("DTU (2/2 scenes)"), std::string::npos) << table;
  EXPECT_NE(table.find("Method      rel     tau     rel     tau"), std::string::npos) << table;
  EXPECT_NE(table.find("stub        0.0     100.0   0.0     100.0"), std::string::npos) << table;
}

TEST(Runner, ScoreSceneRejectsMismatchedReconstructions) {
  EvalScene truth;
  truth.images.resize(2);
  truth.depths = {cv::Mat(4, 4, CV_32FC1, cv::Scalar(1)), cv::Mat(4, 4, CV_32FC1, cv::Scalar(1))};
  truth.intrinsics.assign(2, Intrinsics{2, 0, 2, 0, 2, 2, 0, 0, 1});
  truth.poses.assign(2, IdentityPose());
  align::Scene pred;
  pred.pts3d = {torch::zeros({4, 4, 3})};
  pred.poses_c2w = torch::eye(4).unsqueeze(0);
  EXPECT_THROW(ScoreScene(DatasetKind::kSevenScenes, truth, pred, EvalOptions()), Error);
  pred.pts3d = {torch::zeros({4, 4, 3}), torch::zeros({4, 5, 3})};
  pred.poses_c2w = torch::eye(4).repeat({2, 1, 1});
  EXPECT_THROW(ScoreScene(DatasetKind::kSevenScenes, truth, pred, EvalOptions()), Error);
  pred.pts3d = {torch::zeros({4, 4, 3}), torch::zeros({4, 4, 3})};
  pred.depthmaps = {torch::ones({4, 4}), torch::ones({4, 5})};
  EXPECT_THROW(ScoreScene(DatasetKind::kSevenScenes, truth, pred, EvalOptions()), Error);
}

// The real pipeline (network + alignment) end to end on two tiny synthetic scenes with a small
// random model: the numbers mean nothing, the run and the table must be well formed.
TEST(Runner, EndToEndWithASmallRandomModel) {
  const char* source = std::getenv("TEST3R_SOURCE_DIR");
  if (source == nullptr) GTEST_SKIP() << "TEST3R_SOURCE_DIR is not set";
  TempDir d;
  model::Dust3r net =
      model::RandomModel(model::ReadConfigFile(std::string(source) + "/configs/small_random.json"));
  recon::ReconstructOptions ro;
  ro.size = 128;
  ro.align.niter = 20;
  ro.focal = 110;  // a random network's points make the focal estimate NaN
  ro.align.schedule = "linear";
  EvalOptions o;
  o.dataset = DatasetKind::kSynthetic;
  o.data.root = WriteSynthetic(d.path + "/data");
  o.data.size = 128;
  o.data.patch_size = 16;
  o.out_dir = d.path + "/out";
  o.method = "random";
  ModelEvalOptions mo;
  mo.recon = ro;
  const EvalSummary s = EvaluateModel(net, o, mo).summary;
  ASSERT_EQ(s.succeeded, 2) << s.scenes[0].error << " / " << s.scenes[1].error;
  for (const SceneResult& r : s.scenes) {
    EXPECT_TRUE(std::isfinite(r.reconstruction.acc) && r.reconstruction.acc > 0);
    EXPECT_TRUE(r.reconstruction.nc >= 0 && r.reconstruction.nc <= 1);
    EXPECT_EQ(r.reconstruction.gt_points, 3u * 128 * 96);
    EXPECT_TRUE(r.view_depth.abs_rel >= 0 && r.view_depth.delta_1_25 <= 1) << r.view_depth.abs_rel;
  }
  const std::string table = FormatTable(s);
  EXPECT_NE(table.find("Synthetic (2/2 scenes)"), std::string::npos) << table;
  EXPECT_NE(table.find("random "), std::string::npos) << table;
  EXPECT_EQ(std::count(table.begin(), table.end(), '\n'), 6) << table;
}

TEST(Runner, ParseShardAcceptsKOverNOnly) {
  const Shard s = ParseShard("1/3");
  EXPECT_EQ(s.index, 1);
  EXPECT_EQ(s.count, 3);
  EXPECT_EQ(ShardScenes(7, s), (std::vector<int>{1, 4}));
  EXPECT_EQ(ShardScenes(7, ParseShard("0/1")).size(), 7u);
  EXPECT_TRUE(ShardScenes(2, ParseShard("5/8")).empty());
  for (const char* bad :
       {"3/2", "2/2", "0/0", "x/2", "-1/2", "1/", "/2", "1/2x", " 1/2", "1", ""}) {
    try {
      ParseShard(bad);
      ADD_FAILURE() << bad;
    } catch (const OptionError& e) {
      EXPECT_EQ(e.option(), "shard");
      EXPECT_NE(std::string(e.what()).find(std::string("shard ") + bad + ":"), std::string::npos)
          << e.what();
    }
  }
}

TEST(Runner, SceneRecordsReadBackExactlyAndRefuseOtherRuns) {
  SceneResult r;
  r.scene = "chess/seq-03";
  r.ok = true;
  r.views = 3;
  r.reconstruction.acc = 0.1 + 1e-17;
  r.reconstruction.nc_med = std::nan("");
  r.reconstruction.icp_transform[3] = 1.0 / 3;
  r.reconstruction.gt_points = 12345;
  const nlohmann::json settings = {{"method", "m"}, {"align.niter", 300}};
  const std::string text = SceneRecordJson(DatasetKind::kSevenScenes, r, settings);
  std::string why;
  const auto back =
      ParseSceneRecord(text, DatasetKind::kSevenScenes, "chess/seq-03", settings, &why);
  ASSERT_TRUE(back) << why;
  EXPECT_EQ(back->reconstruction.acc, r.reconstruction.acc);
  EXPECT_TRUE(std::isnan(back->reconstruction.nc_med));
  EXPECT_EQ(back->reconstruction.icp_transform, r.reconstruction.icp_transform);
  EXPECT_EQ(back->reconstruction.gt_points, 12345u);
  EXPECT_EQ(text.find("seconds"), std::string::npos);
  EXPECT_FALSE(ParseSceneRecord(text, DatasetKind::kSevenScenes, "chess/seq-03",
                                {{"method", "m"}, {"align.niter", 30}}, &why));
  EXPECT_EQ(why, "from other settings (align.niter)");
  EXPECT_FALSE(ParseSceneRecord(text, DatasetKind::kSevenScenes, "fire/seq-03", settings, &why));
  EXPECT_EQ(why, "the result of another scene");
  EXPECT_FALSE(ParseSceneRecord(text, DatasetKind::kNrgbd, "chess/seq-03", settings, &why));
  EXPECT_FALSE(ParseSceneRecord(text.substr(0, text.size() / 2), DatasetKind::kSevenScenes,
                                "chess/seq-03", settings, &why));
  EXPECT_NE(why.find("incomplete or not JSON"), std::string::npos) << why;
  nlohmann::json j = io::ParseJsonWithInfinity(text, "");
  j.erase("comp_med");
  EXPECT_FALSE(ParseSceneRecord(io::DumpJsonWithInfinity(j), DatasetKind::kSevenScenes,
                                "chess/seq-03", settings, &why));
  EXPECT_NE(why.find("comp_med"), std::string::npos) << why;
}

// Resume keeps complete files as they are (bytes and mtime) and re-runs missing, corrupt or
// other-settings ones; the tables are those of the first run.
TEST(Runner, ResumeReadsCompleteScenesAndRerunsTheOthers) {
  at::set_num_threads(1);  // Open3D's multi-threaded ICP is not bit-reproducible
  TempDir d;
  EvalOptions o;
  o.dataset = DatasetKind::kSynthetic;
  o.data.root = WriteSynthetic(d.path + "/data");
  o.data.size = 64;
  o.data.patch_size = 16;
  o.out_dir = d.path + "/out";
  o.method = "stub";
  const std::unique_ptr<Dataset> dataset = Dataset::Open(o.dataset, o.data);
  const GroundTruthStub stub(*dataset);
  int calls = 0;
  const ReconstructFn counted = [&](std::vector<image::Image>, const SceneContext& ctx) {
    ++calls;
    return stub(ctx);
  };
  RunEvaluation(o, counted);
  EXPECT_EQ(calls, 2);
  const std::string dir = o.out_dir + "/synthetic/";
  auto tables = [&] {
    return ReadFile(dir + "summary.json") + ReadFile(dir + "results.csv") +
           ReadFile(dir + "table.txt");
  };
  const std::string first_tables = tables();
  const std::string kept = dir + "scenes/scene_000_seq-01.json",
                    redo = dir + "scenes/scene_001_seq-01.json";
  const std::string kept_bytes = ReadFile(kept);
  const auto kept_time = fs::last_write_time(kept);
  const std::string redo_bytes = ReadFile(redo);

  o.resume = true;
  WriteFileAtomic(redo, redo_bytes.substr(0, 100));  // as if cut off
  std::vector<std::string> log;
  const EvalSummary s =
      RunEvaluation(o, counted, [&](int, int, const std::string& scene, const SceneResult* r) {
        if (r) log.push_back(scene + (r->resumed ? " skipped" : " run") + " " + r->rerun_reason);
      });
  EXPECT_EQ(calls, 3);
  ASSERT_EQ(log.size(), 2u);
  EXPECT_EQ(log[0], "scene_000/seq-01 skipped ");
  EXPECT_NE(log[1].find("scene_001/seq-01 run incomplete or not JSON"), std::string::npos)
      << log[1];
  EXPECT_EQ(ReadFile(kept), kept_bytes);
  EXPECT_EQ(fs::last_write_time(kept), kept_time);
  EXPECT_EQ(ReadFile(redo), redo_bytes);
  EXPECT_EQ(tables(), first_tables);
  EXPECT_NE(ReadFile(dir + "timings.csv").find("scene_000/seq-01,skipped (done),,"),
            std::string::npos);

  fs::remove(redo);
  RunEvaluation(o, counted);
  EXPECT_EQ(calls, 4);
  EXPECT_EQ(tables(), first_tables);

  o.settings["model"] = "another";
  log.clear();
  RunEvaluation(o, counted, [&](int, int, const std::string& scene, const SceneResult* r) {
    if (r) log.push_back(scene + " " + r->rerun_reason);
  });
  EXPECT_EQ(calls, 6);
  EXPECT_EQ(log[0], "scene_000/seq-01 from other settings (model)");
}

}  // namespace
}  // namespace test3r::eval
