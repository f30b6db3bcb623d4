// The synth / metrics / eval subcommands through the real binary.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <torch/torch.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <thread>

#include "cli_testing.h"
#include "test3r/io/json.h"
#include "test3r/io/ply.h"
#include "test3r/io/safetensors.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::eval {
namespace {

using namespace test3r::cli::testing;  // NOLINT

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test3r::testing::MakeTempDir("eval_cli"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string dir_;
};

// `test3r ARGS` in the background, its output to `log`.
pid_t StartCli(const std::string& args, const std::string& log) {
  const std::string command = "exec " + CliPath() + " " + args + " >" + log + " 2>&1";
  const pid_t pid = fork();
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

int WaitCli(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string Tables(const std::string& dir) {
  std::string all;
  for (const char* f : {"summary.json", "results.csv", "table.txt"}) {
    all += std::string(f) + ":\n" + ReadFile(dir + "/synthetic/" + f);
  }
  return all;
}

io::PointCloud Cloud(const at::Tensor& t) {
  const at::Tensor c = t.to(torch::kFloat32).contiguous();
  io::PointCloud cloud;
  cloud.xyz.assign(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
  return cloud;
}

TEST_F(CliTest, MetricsReproducesTheFixtureThroughPlyFiles) {
  TEST3R_REQUIRE_CLI();
  TEST3R_REQUIRE_FIXTURES();
  const io::TensorFile f =
      io::LoadSafetensors(test3r::testing::FixturesDir() + "/metrics/metrics.safetensors");
  for (const std::string prefix : {"", "perturbed."}) {
    const std::string pred = prefix.empty() ? "input.pred_pts" : "perturbed.input_pred_pts";
    io::WritePly(dir_ + "/pred.ply", Cloud(f.at(pred)));
    io::WritePly(dir_ + "/gt.ply", Cloud(f.at("input.gt_pts")));
    const CliResult r = RunCli("metrics --pred " + dir_ + "/pred.ply --gt " + dir_ +
                               "/gt.ply --icp-threshold 0.1 --json " + dir_ + "/m.json");
    ASSERT_EQ(r.rc, 0) << r.err;
    EXPECT_NE(r.out.find("acc_med"), std::string::npos) << r.out;
    const nlohmann::json j = io::ReadJsonFile(dir_ + "/m.json");
    for (const char* key :
         {"acc", "acc_med", "comp", "comp_med", "nc1", "nc1_med", "nc2", "nc2_med"}) {
      const double want = f.at(prefix + "out." + key).item<double>();
      const double got = j.at(key).get<double>();
      EXPECT_LE(std::abs(got - want), 1e-4 * std::abs(want)) << prefix << key;
    }
    const double nc =
        0.5 * (f.at(prefix + "out.nc1").item<double>() + f.at(prefix + "out.nc2").item<double>());
    EXPECT_NEAR(j.at("nc").get<double>(), nc, 1e-4 * nc);
    EXPECT_TRUE(j.contains("nc_med"));
  }
}

TEST_F(CliTest, MetricsErrorsAreOneLine) {
  TEST3R_REQUIRE_CLI();
  WriteFileAtomic(dir_ + "/bad.ply", "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n");
  const CliResult r = RunCli("metrics --pred " + dir_ + "/bad.ply --gt " + dir_ + "/bad.ply");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("bad.ply"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

// Two tiny scenes, one of them broken: it is reported and the other is evaluated.
TEST_F(CliTest, SynthThenEvalWithABrokenScene) {
  TEST3R_REQUIRE_CLI();
  const char* source = std::getenv("TEST3R_SOURCE_DIR");
  if (source == nullptr) GTEST_SKIP() << "TEST3R_SOURCE_DIR is not set";
  const std::string data = dir_ + "/data";
  CliResult r = RunCli("synth --out " + data +
                       " --scenes 2 --views 3 --seed 4 --width 64 --height 48 --style contrast "
                       "--focal-range 0.8,1.0");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::exists(data + "/scene_001/seq-01/frame-000002.color.png"));
  fs::remove(data + "/scene_000/seq-01/frame-000001.pose.txt");
  r = RunCli("eval --dataset synthetic --root " + data + " --dtype fp32 --random-init " + source +
             "/configs/small_random.json --size 128 --niter 5 --focal 110 --threads 2 --out " +
             dir_ + "/out --method tiny");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("Synthetic (1/2 scenes)"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("scene_000/seq-01 failed: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("frame-000001.pose.txt"), std::string::npos) << r.err;
  EXPECT_NE(r.out.find("failed: scene_000/seq-01"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("tiny "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("AbsRel  d<1.25  d<1.03"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("constant depth"), std::string::npos) << r.out;
  EXPECT_NE(ReadFile(dir_ + "/out/synthetic/summary.json").find("\"depth_delta_1_25\""),
            std::string::npos);
  EXPECT_TRUE(fs::exists(dir_ + "/out/synthetic/results.csv"));
  EXPECT_TRUE(fs::exists(dir_ + "/out/synthetic/scenes/scene_001_seq-01.json"));

  // Every scene failing is a failed run, with its table and records still written.
  fs::remove(data + "/scene_001/seq-01/frame-000001.pose.txt");
  r = RunCli("eval --dataset synthetic --root " + data + " --dtype fp32 --random-init " + source +
             "/configs/small_random.json --size 128 --niter 5 --threads 2 --out " + dir_ +
             "/out_failed");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("eval: all 2 scenes failed"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(dir_ + "/out_failed/synthetic/results.csv"));

  r = RunCli("eval --dataset nope --root " + data + " --dtype fp32 --random-init " + source +
             "/configs/small_random.json --out " + dir_ + "/out");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("unknown dataset 'nope'"), std::string::npos) << r.err;
}

TEST_F(CliTest, EvalWithTestTimeTrainingSavesAndReloadsPrompts) {
  TEST3R_REQUIRE_CLI();
  const char* source = std::getenv("TEST3R_SOURCE_DIR");
  if (source == nullptr) GTEST_SKIP() << "TEST3R_SOURCE_DIR is not set";
  const std::string data = dir_ + "/data";
  CliResult r =
      RunCli("synth --out " + data + " --scenes 1 --views 3 --seed 5 --width 64 --height 48");
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::string base = "eval --dataset synthetic --root " + data +
                           " --dtype fp32 --random-init " + source +
                           "/configs/small_random.json --size 64 --niter 5 --threads 2 ";
  r = RunCli(base + "--ttt --ttt-epochs 1 --ttt-lr 1e-4 --prompt-length 4 --max-triplets 6 " +
             "--save-prompts " + dir_ + "/prompts --out " + dir_ + "/ttt");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("Test3R consistency |X1 - X2| over the triplets, mean of 1 scenes"),
            std::string::npos)
      << r.out;
  EXPECT_TRUE(fs::exists(dir_ + "/ttt/synthetic/ttt.csv"));
  ASSERT_TRUE(fs::exists(dir_ + "/prompts/scene_000_seq-01.safetensors"));
  r = RunCli(base + "--load-prompts " + dir_ + "/prompts --out " + dir_ + "/loaded");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("Synthetic (1/1 scenes)"), std::string::npos) << r.out;
  r = RunCli(base + "--load-prompts " + dir_ + "/nowhere --out " + dir_ + "/bad");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("--load-prompts " + dir_ + "/nowhere: not a directory"), std::string::npos)
      << r.err;
}

// Tiny scenes and one thread: Open3D's multi-threaded ICP differs in the last bits from run to run.
std::string SynthAndEvalArgs(const std::string& dir, int scenes) {
  const CliResult r = RunCli("synth --out " + dir + "/data --scenes " + std::to_string(scenes) +
                             " --views 3 --seed 4 --width 64 --height 48");
  EXPECT_EQ(r.rc, 0) << r.err;
  return "eval --dataset synthetic --root " + dir + "/data --dtype fp32 --random-init " +
         SmallConfig() + " --size 64 --niter 5 --focal 55 --threads 1 --method tiny ";
}

TEST_F(CliTest, EvalResumedAfterSigkillGivesTheTablesOfAnUninterruptedRun) {
  TEST3R_REQUIRE_CLI();
  const std::string eval = SynthAndEvalArgs(dir_, 4);
  const CliResult whole = RunCli(eval + "--out " + dir_ + "/whole");
  ASSERT_EQ(whole.rc, 0) << whole.err;

  const std::string first = dir_ + "/cut/synthetic/scenes/scene_000_seq-01.json";
  const pid_t pid = StartCli(eval + "--out " + dir_ + "/cut", dir_ + "/cut.log");
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (!fs::exists(first) && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  kill(pid, SIGKILL);
  EXPECT_EQ(WaitCli(pid), -1) << ReadFile(dir_ + "/cut.log");
  ASSERT_TRUE(fs::exists(first));
  EXPECT_FALSE(fs::exists(dir_ + "/cut/synthetic/summary.json"));  // killed before the end
  for (const auto& e : fs::recursive_directory_iterator(dir_ + "/cut"))
    EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos) << e.path();
  const std::string first_bytes = ReadFile(first);
  const auto first_time = fs::last_write_time(first);

  const CliResult resumed = RunCli(eval + "--out " + dir_ + "/cut --resume");
  ASSERT_EQ(resumed.rc, 0) << resumed.err;
  EXPECT_NE(resumed.err.find("scene_000/seq-01: skipped (done)"), std::string::npos) << resumed.err;
  EXPECT_EQ(ReadFile(first), first_bytes);
  EXPECT_EQ(fs::last_write_time(first), first_time);
  EXPECT_EQ(Tables(dir_ + "/cut"), Tables(dir_ + "/whole"));
  EXPECT_NE(ReadFile(dir_ + "/cut/synthetic/timings.csv").find("skipped (done)"),
            std::string::npos);
}

TEST_F(CliTest, EvalShardsInTwoProcessesMergeIntoTheWholeRun) {
  TEST3R_REQUIRE_CLI();
  const std::string eval = SynthAndEvalArgs(dir_, 3);
  const pid_t a = StartCli(eval + "--shard 0/2 --out " + dir_ + "/a", dir_ + "/a.log");
  const pid_t b = StartCli(eval + "--shard 1/2 --out " + dir_ + "/b", dir_ + "/b.log");
  const CliResult whole = RunCli(eval + "--out " + dir_ + "/whole");
  ASSERT_EQ(whole.rc, 0) << whole.err;
  ASSERT_EQ(WaitCli(a), 0) << ReadFile(dir_ + "/a.log");
  ASSERT_EQ(WaitCli(b), 0) << ReadFile(dir_ + "/b.log");
  EXPECT_NE(ReadFile(dir_ + "/a.log").find("Synthetic (2/2 scenes)"), std::string::npos);
  const CliResult merged = RunCli("eval-merge " + dir_ + "/merged " + dir_ + "/a " + dir_ + "/b");
  ASSERT_EQ(merged.rc, 0) << merged.err;
  EXPECT_NE(merged.out.find("Synthetic (3/3 scenes)"), std::string::npos) << merged.out;
  EXPECT_EQ(Tables(dir_ + "/merged"), Tables(dir_ + "/whole"));
}

// An earlier evaluation's files in OUT/<dataset>/ (or a user's results.csv there) are continued
// with --resume or replaced with --overwrite, never silently: without either, one line naming the
// file and nothing changed.
TEST_F(CliTest, EvalRefusesToReplaceAnEarlierEvaluationWithoutOverwrite) {
  TEST3R_REQUIRE_CLI();
  const std::string eval = SynthAndEvalArgs(dir_, 1);
  const std::string results = dir_ + "/out/synthetic/results.csv";
  fs::create_directories(dir_ + "/out/synthetic");
  WriteFileAtomic(results, "a user's table\n");
  ExpectOneLineError(RunCli(eval + "--out " + dir_ + "/out"),
                     "eval: " + results +
                         " exists (an earlier evaluation): pass --resume to continue it or "
                         "--overwrite to replace it");
  EXPECT_EQ(ReadFile(results), "a user's table\n");
  EXPECT_FALSE(fs::exists(dir_ + "/out/synthetic/run.json"));

  CliResult r = RunCli(eval + "--out " + dir_ + "/out --overwrite");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(ReadFile(results).rfind("scene,views,", 0), 0u) << ReadFile(results);
  const std::string tables = Tables(dir_ + "/out");
  // A rerun of a complete evaluation: refused (naming the first of its files), resumed, replaced.
  ExpectOneLineError(RunCli(eval + "--out " + dir_ + "/out"), results + " exists");
  r = RunCli(eval + "--out " + dir_ + "/out --resume");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("skipped (done)"), std::string::npos) << r.err;
  EXPECT_EQ(Tables(dir_ + "/out"), tables);
  // Only the scene files of a killed run: refused as well.
  fs::create_directories(dir_ + "/cut/synthetic/scenes");
  ExpectOneLineError(RunCli(eval + "--out " + dir_ + "/cut"),
                     dir_ + "/cut/synthetic/scenes exists");
}

TEST_F(CliTest, BadShardsAndMergeRefusalsAreOneLineErrors) {
  TEST3R_REQUIRE_CLI();
  const std::string eval = SynthAndEvalArgs(dir_, 2);
  for (const std::string shard : {"3/2", "0/0", "x/2", "-1/2", "1/"}) {
    const CliResult r = RunCli(eval + "--out " + dir_ + "/bad --shard=" + shard);
    ExpectOneLineError(r, "--shard " + shard + ": ");
    EXPECT_FALSE(fs::exists(dir_ + "/bad"));
  }
  ASSERT_EQ(RunCli(eval + "--shard 0/2 --out " + dir_ + "/a").rc, 0);
  std::string other = eval;
  other.replace(other.find("--niter 5"), 9, "--niter 6");
  ASSERT_EQ(RunCli(other + "--shard 1/2 --out " + dir_ + "/b").rc, 0);
  ExpectOneLineError(RunCli("eval-merge " + dir_ + "/m " + dir_ + "/a"),
                     "scene scene_001/seq-01 is in none of the 1 shard dirs");
  ExpectOneLineError(RunCli("eval-merge " + dir_ + "/m " + dir_ + "/a " + dir_ + "/a"),
                     dir_ + "/a: scene scene_000/seq-01 is also in " + dir_ + "/a");
  ExpectOneLineError(RunCli("eval-merge " + dir_ + "/m " + dir_ + "/a " + dir_ + "/b"),
                     dir_ + "/b: other settings than " + dir_ + "/a (align.niter)");
  ExpectOneLineError(RunCli("eval-merge " + dir_ + "/m " + dir_ + "/a " + dir_ + "/none"),
                     dir_ + "/none: not a directory");
  EXPECT_FALSE(fs::exists(dir_ + "/m"));
}

}  // namespace
}  // namespace test3r::eval
