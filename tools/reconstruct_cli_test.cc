// `test3r reconstruct` and `test3r align` end to end through the built CLI: outputs, the summary,
// --save-pairs -> align, known poses and focals, errors (one line naming the file or value,
// non-zero exit, no outputs), and upstream parity of `align` on the ga_synthetic fixture.

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli_testing.h"
#include "test3r/io/json.h"
#include "test3r/io/safetensors.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace {

using namespace test3r::cli::testing;  // NOLINT

// (Random weights can give non-finite cameras: cameras.json then holds Python's NaN tokens.)
nlohmann::json Cameras(const std::string& dir) {
  return test3r::io::ReadJsonFile(dir + "/cameras.json");
}

bool SameValues(const at::Tensor& a, const at::Tensor& b, double atol) {
  return a.sizes() == b.sizes() && torch::allclose(a, b, 0, atol, /*equal_nan=*/true);
}

at::Tensor Poses(const nlohmann::json& j) {
  std::vector<double> v;
  for (const auto& e : j["images"])
    for (const auto& row : e["cam_to_world"])
      for (const auto& x : row) v.push_back(x.get<double>());
  return torch::tensor(v, torch::kFloat64).reshape({-1, 4, 4});
}

at::Tensor Focals(const nlohmann::json& j) {
  std::vector<double> v;
  for (const auto& e : j["images"]) v.push_back(e["focal"].get<double>());
  return torch::tensor(v, torch::kFloat64);
}

class ReconstructCli : public ::testing::Test {
 protected:
  void SetUp() override {
    TEST3R_REQUIRE_CLI();
    dir_ = test3r::testing::MakeTempDir("t3recon");
    fs::create_directories(dir_ + "/img");
    // Overlapping crops of one smooth random picture.
    cv::Mat big(200, 300, CV_8UC3);
    cv::theRNG().state = 7;
    cv::randu(big, cv::Scalar::all(0), cv::Scalar::all(255));
    cv::GaussianBlur(big, big, cv::Size(0, 0), 4);
    for (int i = 0; i < 3; ++i)
      cv::imwrite(dir_ + "/img/v" + std::to_string(i) + ".png",
                  big(cv::Rect(20 * i, 10, 160, 120)));
    cv::imwrite(dir_ + "/portrait.png", big(cv::Rect(100, 0, 90, 140)));
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  std::string Base() const {
    return "reconstruct --dtype fp32 --random-init " + SmallConfig() + " --size 224 --threads 1 ";
  }
  std::string Images() const {
    return dir_ + "/img/v0.png " + dir_ + "/img/v1.png " + dir_ + "/img/v2.png";
  }
  std::string dir_;
};

TEST_F(ReconstructCli, WritesTheSceneAndTheSummary) {
  const std::string out = dir_ + "/out";
  const CliResult r = RunCli(Base() + Images() + " --niter 10 --out " + out + " --save-pairs " +
                             dir_ + "/pairs.safetensors --save-pairs-images");
  ASSERT_EQ(r.rc, 0) << r.err;
  for (const char* s :
       {"images: 3", "pairs: 6", "encoder ran 3 images", "final loss", "time per stage", "load",
        "ttt", "inference", "alignment", "export", "peak memory"})
    EXPECT_NE(r.out.find(s), std::string::npos) << s << "\n" << r.out;
  EXPECT_NE(r.err.find("alignment ["), std::string::npos) << r.err;
  for (const char* f : {"scene.npz", "scene.ply", "scene.glb", "cameras.json",
                        "sparse/0/points3D.txt", "depth/002.png", "preview/001_conf.png"})
    EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
  EXPECT_FALSE(fs::exists(out + "/.test3r_write_probe"));
  const nlohmann::json cams = Cameras(out);
  ASSERT_EQ(cams["images"].size(), 3u);
  EXPECT_EQ(cams["images"][0]["width"], 224);
  EXPECT_EQ(cams["images"][0]["original_width"], 160);

  // The saved predictions alone give the same alignment.
  const CliResult a =
      RunCli("align --pairs " + dir_ + "/pairs.safetensors --niter 10 --threads 1 --out " + dir_ +
             "/aligned");
  ASSERT_EQ(a.rc, 0) << a.err;
  EXPECT_NE(a.out.find("final loss"), std::string::npos) << a.out;
  const nlohmann::json again = Cameras(dir_ + "/aligned");
  EXPECT_TRUE(SameValues(Poses(again), Poses(cams), 1e-4));
  EXPECT_EQ(again["images"][1]["path"], cams["images"][1]["path"]);
  EXPECT_EQ(again["images"][1]["original_width"], 160);
  EXPECT_TRUE(SameValues(torch::tensor({again["final_loss"].get<double>()}),
                         torch::tensor({cams["final_loss"].get<double>()}), 1e-6));

  // Known poses are kept, a known focal is used as given.
  nlohmann::json known = {{"images", nlohmann::json::array()}};
  std::vector<double> given;
  for (int i = 0; i < 3; ++i) {
    const double c = std::cos(0.1 * i), s = std::sin(0.1 * i);
    const std::vector<std::vector<double>> pose = {
        {c, 0, s, 0.3 * i}, {0, 1, 0, 0}, {-s, 0, c, 0}, {0, 0, 0, 1}};
    for (const auto& row : pose) given.insert(given.end(), row.begin(), row.end());
    known["images"].push_back({{"cam_to_world", pose},
                               {"K", {{200, 0, 112}, {0, 200, 112}, {0, 0, 1}}},
                               {"width", 224},
                               {"height", 224}});
  }
  test3r::WriteFileAtomic(dir_ + "/known.json", known.dump());
  const CliResult k = RunCli(Base() + Images() + " --niter 5 --poses " + dir_ +
                             "/known.json --out " + dir_ + "/known");
  ASSERT_EQ(k.rc, 0) << k.err;
  const nlohmann::json kept = Cameras(dir_ + "/known");
  EXPECT_TRUE(
      SameValues(Poses(kept), torch::tensor(given, torch::kFloat64).reshape({3, 4, 4}), 1e-5));
  EXPECT_LT((Focals(kept) - 200).abs().max().item<double>(), 1e-3);
  const CliResult f =
      RunCli(Base() + Images() + " --niter 5 --focal 150 --clean-depth --mask-sky --out " + dir_ +
             "/focal");
  ASSERT_EQ(f.rc, 0) << f.err;
  EXPECT_LT((Focals(Cameras(dir_ + "/focal")) - 150).abs().max().item<double>(), 1e-3);
  ExpectOneLineError(RunCli(Base() + dir_ + "/img/v0.png --poses " + dir_ + "/known.json --out " +
                            dir_ + "/wrong"),
                     "known.json: 3 cameras for 2 images");
  EXPECT_FALSE(fs::exists(dir_ + "/wrong"));
}

TEST_F(ReconstructCli, DirectoryOfMixedSizesAndALoneImage) {
  fs::copy_file(dir_ + "/portrait.png", dir_ + "/img/v3.png");
  // At 512 the landscape crops become 512x384 and the portrait 320x512 (at 224 all are square).
  const CliResult r =
      RunCli("reconstruct --dtype fp32 --random-init " + SmallConfig() + " --threads 1 --images " +
             dir_ + "/img --niter 3 --batch-size 4 --out " + dir_ + "/mixed");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("mixed sizes"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("pairs: 12"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("decoder 12 pairs in 12 batches"), std::string::npos) << r.out;
  EXPECT_EQ(Cameras(dir_ + "/mixed")["images"].size(), 4u);

  const CliResult one = RunCli(Base() + dir_ + "/portrait.png --out " + dir_ + "/one");
  ASSERT_EQ(one.rc, 0) << one.err;
  EXPECT_NE(one.out.find("pair viewer"), std::string::npos) << one.out;
  EXPECT_NE(one.out.find("encoder ran 1 images"), std::string::npos) << one.out;
  EXPECT_EQ(Cameras(dir_ + "/one")["images"].size(), 2u);
}

TEST_F(ReconstructCli, BadInputsFailCleanly) {
  const std::string out = dir_ + "/bad";
  ExpectOneLineError(RunCli(Base() + "--out " + out), "no images");
  fs::create_directories(dir_ + "/empty");
  ExpectOneLineError(RunCli(Base() + "--images " + dir_ + "/empty --out " + out), dir_ + "/empty");
  ExpectOneLineError(
      RunCli(Base() + dir_ + "/img/v0.png " + dir_ + "/img/missing.jpg --out " + out),
      "missing.jpg");
  test3r::WriteFileAtomic(dir_ + "/garbage.png", "not an image");
  ExpectOneLineError(RunCli(Base() + dir_ + "/img/v0.png " + dir_ + "/garbage.png --out " + out),
                     "garbage.png");
  ExpectOneLineError(RunCli(Base() + Images() + " --schedule steps --out " + out),
                     "--schedule steps");
  EXPECT_FALSE(fs::exists(out));
  // An output directory that cannot be created (its parent is a file; root may write anywhere).
  ExpectOneLineError(RunCli(Base() + Images() + " --out " + dir_ + "/garbage.png/sub"),
                     dir_ + "/garbage.png/sub");
  ExpectOneLineError(RunCli("align --pairs " + dir_ + "/garbage.png --out " + out), "garbage.png");
  EXPECT_FALSE(fs::exists(out));
}

// Outputs never overwrite what the run reads: a photo given as --save-pairs, or the checkpoint
// being loaded given as tune --out, is refused before any work and left as it was.
TEST_F(ReconstructCli, NeverOverwritesAnInput) {
  const std::string photo = dir_ + "/img/v0.png";
  const std::string before = test3r::ReadFile(photo);
  ExpectOneLineError(RunCli(Base() + Images() + " --save-pairs " + dir_ + "/img/../img/v0.png" +
                            " --out " + dir_ + "/o1"),
                     "is an input of this run");
  EXPECT_EQ(test3r::ReadFile(photo), before);
  EXPECT_FALSE(fs::exists(dir_ + "/o1"));
  const char* source = std::getenv("TEST3R_SOURCE_DIR");
  if (source == nullptr) GTEST_SKIP() << "TEST3R_SOURCE_DIR is not set";
  fs::copy(std::string(source) + "/models/test3r_small", dir_ + "/model");
  const std::string weights = test3r::ReadFile(dir_ + "/model/model.safetensors");
  ExpectOneLineError(RunCli("tune --weights " + dir_ + "/model --threads 1 --out " + dir_ +
                            "/model/model.safetensors " + Images()),
                     "--out " + dir_ + "/model/model.safetensors: is an input");
  EXPECT_EQ(test3r::ReadFile(dir_ + "/model/model.safetensors"), weights);
}

// --overwrite never replaces an input that sits inside OUT at an output's path, never deletes
// through a symlinked folder that a forged record names, and ignores an entry with a NUL.
TEST_F(ReconstructCli, OverwriteSparesInputsInsideOutAndFilesBehindLinks) {
  const std::string out = dir_ + "/o";
  ASSERT_EQ(RunCli(Base() + Images() + " --niter 2 --no-viewer --out " + out).rc, 0);
  ASSERT_TRUE(fs::exists(out + "/depth/000.png"));
  // The user puts a photo where the run writes a depth map, and gives it as an input.
  fs::copy_file(dir_ + "/img/v1.png", out + "/depth/000.png", fs::copy_options::overwrite_existing);
  const std::string photo = test3r::ReadFile(out + "/depth/000.png");
  ExpectOneLineError(RunCli(Base() + out + "/depth/000.png " + dir_ + "/img/v0.png --niter 2 " +
                            "--no-viewer --overwrite --out " + out),
                     "depth/000.png");
  EXPECT_EQ(test3r::ReadFile(out + "/depth/000.png"), photo);

  // A forged record: a file behind a symlinked folder, and a user's file under a NUL spelling.
  fs::create_directories(dir_ + "/victims");
  test3r::WriteFileAtomic(dir_ + "/victims/v.txt", "not the run's");
  fs::create_directory_symlink(dir_ + "/victims", out + "/linkdir");
  test3r::WriteFileAtomic(out + "/notes.txt", "the user's");
  nlohmann::json record = test3r::io::ReadJsonFile(out + "/.test3r-outputs.json");
  record["files"].push_back("linkdir/v.txt");
  record["files"].push_back(std::string("notes.txt\0x", 11));
  test3r::WriteFileAtomic(out + "/.test3r-outputs.json", record.dump());
  ASSERT_EQ(RunCli(Base() + Images() + " --niter 2 --no-viewer --overwrite --out " + out).rc, 0);
  EXPECT_TRUE(fs::exists(dir_ + "/victims/v.txt"));
  EXPECT_TRUE(fs::exists(out + "/notes.txt"));
  EXPECT_TRUE(fs::exists(out + "/scene.npz"));
}

TEST_F(ReconstructCli, TestTimeTrainingSavesPromptsThatLoadBack) {
  const std::string prompts = dir_ + "/prompts.safetensors";
  const std::string ttt = " --ttt --ttt-epochs 1 --ttt-lr 1e-4 --prompt-length 4 --max-triplets 4 ";
  CliResult r = RunCli(Base() + Images() + ttt + "--niter 5 --out " + dir_ + "/out_ttt" +
                       " --save-prompts " + prompts);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("consistency |X1 - X2| over the triplet set: before"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("wrote the tuned prompts to"), std::string::npos) << r.out;
  ASSERT_TRUE(fs::exists(prompts));
  r = RunCli(Base() + Images() + " --niter 5 --load-prompts " + prompts + " --out " + dir_ +
             "/out_loaded");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir_ + "/out_loaded/scene.npz"));

  ExpectOneLineError(
      RunCli(Base() + Images() + " --save-prompts " + prompts + " --out " + dir_ + "/o1"),
      "--save-prompts needs --ttt");
  ExpectOneLineError(
      RunCli(Base() + Images() + ttt + "--load-prompts " + prompts + " --out " + dir_ + "/o2"),
      "give --ttt or --load-prompts, not both");
  ExpectOneLineError(RunCli(Base() + Images() + " --load-prompts " + dir_ + "/none.safetensors" +
                            " --out " + dir_ + "/o3"),
                     "none.safetensors");
  EXPECT_FALSE(fs::exists(dir_ + "/o1/scene.npz"));
  EXPECT_FALSE(fs::exists(dir_ + "/o3/scene.npz"));
}

TEST_F(ReconstructCli, ARerunNeedsOverwriteAndLeavesNoStaleFiles) {
  const std::string out = dir_ + "/rerun";
  ASSERT_EQ(RunCli(Base() + Images() + " --niter 2 --no-viewer --out " + out).rc, 0);
  ASSERT_TRUE(fs::exists(out + "/depth/002.npy"));
  fs::create_directories(out + "/notes");
  test3r::WriteFileAtomic(out + "/notes/mine.txt", "a user's file");
  const auto before = fs::last_write_time(out + "/scene.ply");

  const std::string two = dir_ + "/img/v0.png " + dir_ + "/img/v1.png";
  ExpectOneLineError(RunCli(Base() + two + " --niter 2 --no-viewer --out " + out), "--overwrite");
  EXPECT_EQ(fs::last_write_time(out + "/scene.ply"), before);  // the earlier run is untouched
  EXPECT_TRUE(fs::exists(out + "/depth/002.npy"));

  ASSERT_EQ(RunCli(Base() + two + " --niter 2 --no-viewer --overwrite --out " + out).rc, 0);
  EXPECT_EQ(Cameras(out)["images"].size(), 2u);
  EXPECT_TRUE(fs::exists(out + "/depth/001.npy"));
  for (const char* stale :
       {"depth/002.npy", "depth/002.png", "conf/002.npy", "preview/002_depth.png"})
    EXPECT_FALSE(fs::exists(out + "/" + stale)) << stale;
  EXPECT_TRUE(fs::exists(out + "/notes/mine.txt"));  // not recorded by a run: kept
  for (const auto& entry : fs::directory_iterator(out))
    EXPECT_EQ(entry.path().filename().string().rfind(".test3r-unfinished", 0), std::string::npos);
}

// --save-pairs OUT/pairs.safetensors is valid before OUT exists (the run creates OUT); an existing
// file that is not an input is replaced only with --overwrite.
TEST_F(ReconstructCli, SavePairsIntoANewOutAndOverAFileOnlyWithOverwrite) {
  const std::string out = dir_ + "/new_out";
  const std::string run = Base() + Images() + " --niter 2 --no-viewer ";
  CliResult r = RunCli(run + "--save-pairs " + out + "/pairs.safetensors --out " + out);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::exists(out + "/scene.npz"));
  EXPECT_EQ(test3r::io::LoadSafetensors(out + "/pairs.safetensors").tensors.count("edges"), 1u);
  // The same spelled through a folder that does not exist yet either is still refused.
  ExpectOneLineError(
      RunCli(run + "--save-pairs " + dir_ + "/none/p.safetensors --out " + dir_ + "/o1"),
      "--save-pairs " + dir_ + "/none/p.safetensors: no directory");
  EXPECT_FALSE(fs::exists(dir_ + "/o1"));

  const std::string mine = dir_ + "/mine.safetensors";
  test3r::WriteFileAtomic(mine, "a user's file");
  ExpectOneLineError(RunCli(run + "--save-pairs " + mine + " --out " + dir_ + "/o2"),
                     "--save-pairs " + mine + ": the file exists: pass --overwrite");
  EXPECT_EQ(test3r::ReadFile(mine), "a user's file");
  EXPECT_FALSE(fs::exists(dir_ + "/o2"));
  r = RunCli(run + "--save-pairs " + mine + " --overwrite --out " + dir_ + "/o2");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(test3r::io::LoadSafetensors(mine).metadata.count("format"), 1u);
  // A rerun into the folder it saved the pairs in: with --overwrite only.
  ExpectOneLineError(RunCli(run + "--save-pairs " + out + "/pairs.safetensors --out " + out),
                     "--overwrite");
  r = RunCli(run + "--save-pairs " + out + "/pairs.safetensors --overwrite --out " + out);
  EXPECT_EQ(r.rc, 0) << r.err;
}

// Two images take the pair viewer: nothing is optimised and the loss written is 0, not NaN
// (cameras.json held null; scene.npz, read by the Python suite, held NaN).
TEST_F(ReconstructCli, TwoImagesWriteAFinalLossOfZero) {
  const std::string out = dir_ + "/two";
  const CliResult r =
      RunCli(Base() + dir_ + "/img/v0.png " + dir_ + "/img/v1.png --no-viewer --out " + out);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("pair viewer"), std::string::npos) << r.out;
  const nlohmann::json cams = Cameras(out);
  EXPECT_TRUE(cams["pair_viewer"].get<bool>());
  ASSERT_TRUE(cams["final_loss"].is_number()) << cams["final_loss"];
  EXPECT_EQ(cams["final_loss"].get<double>(), 0.0);
}

TEST_F(ReconstructCli, HelpShowsTheDefaults) {
  const CliResult r = RunCli("reconstruct --help");
  EXPECT_EQ(r.rc, 0);
  for (const char* s : {"--niter", "300", "cosine", "complete", "--min-conf-thr", "--batch-size",
                        "--save-pairs", "--mask-sky", "--clean-depth", "--poses", "--focal",
                        "--overwrite", "[0, 1000000]", "(0, 10]"})
    EXPECT_NE(r.out.find(s), std::string::npos) << s;
}

// Upstream parity through the CLI: the ga_synthetic fixture written in the pairs format (as another
// tool would), aligned by `test3r align`, read back from cameras.json.
TEST(AlignCli, MatchesUpstreamOnTheGaFixture) {
  TEST3R_REQUIRE_CLI();
  TEST3R_REQUIRE_FIXTURES();
  const auto f =
      test3r::io::LoadSafetensors(test3r::testing::FixturesDir() + "/ga_synthetic/ga.safetensors");
  const std::string dir = test3r::testing::MakeTempDir("t3ga");
  test3r::io::SaveSafetensors(
      dir + "/ga_pairs.safetensors",
      {{"edges", f.at("input.edges")},
       {"pred1.pts3d", f.at("input.pred1_pts3d")},
       {"pred1.conf", f.at("input.conf1")},
       {"pred2.pts3d_in_other_view", f.at("input.pred2_pts3d_in_other_view")},
       {"pred2.conf", f.at("input.conf2")}},
      {{"format", "test3r-pairs"}});
  for (const std::string run : {"cosine", "linear"}) {
    const std::string out = dir + "/" + run;
    const CliResult r = RunCli("align --pairs " + dir + "/ga_pairs.safetensors --schedule " + run +
                               " --pair-storage float32 --threads 1 --out " + out);
    ASSERT_EQ(r.rc, 0) << r.err;
    const nlohmann::json cams = Cameras(out);
    const at::Tensor ref = f.at(run + ".final.im_poses").to(torch::kFloat64);
    const at::Tensor pts = f.at(run + ".final.pts3d").reshape({-1, 3}).to(torch::kFloat64);
    const double extent = (std::get<0>(pts.max(0)) - std::get<0>(pts.min(0))).norm().item<double>();
    const at::Tensor poses = Poses(cams);
    double centre = 0, rot = 0;
    for (int64_t i = 0; i < ref.size(0); ++i) {
      centre = std::max(
          centre, (poses[i].narrow(0, 0, 3).select(1, 3) - ref[i].narrow(0, 0, 3).select(1, 3))
                      .norm()
                      .item<double>());
      const at::Tensor r3 =
          poses[i].narrow(0, 0, 3).narrow(1, 0, 3).t().mm(ref[i].narrow(0, 0, 3).narrow(1, 0, 3));
      const double c = std::clamp((r3.trace().item<double>() - 1) / 2, -1.0, 1.0);
      rot = std::max(rot, std::acos(c) * 180 / M_PI);
    }
    const at::Tensor ref_f = f.at(run + ".final.focals").to(torch::kFloat64);
    const double focal = ((Focals(cams) - ref_f).abs() / ref_f).max().item<double>();
    const double ref_loss = f.at(run + ".final_loss_returned").item<double>();
    const double loss = std::abs(cams["final_loss"].get<double>() / ref_loss - 1);
    std::printf(
        "align CLI %s: centre err %.2e of extent (tol 5e-3), rot %.4f deg (tol 0.3), focal rel "
        "%.2e (tol 5e-3), loss rel %.2e (tol 1e-2)\n",
        run.c_str(), centre / extent, rot, focal, loss);
    EXPECT_LE(centre, 5e-3 * extent) << run;
    EXPECT_LE(rot, 0.3) << run;
    EXPECT_LE(focal, 5e-3) << run;
    EXPECT_LE(loss, 0.01) << run;
  }
  fs::remove_all(dir);
}

}  // namespace
