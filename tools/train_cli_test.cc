// train and demo through the real binary.

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "cli_testing.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::train {
namespace {

using namespace test3r::cli::testing;  // NOLINT

CliResult Cli(const std::string& args) { return RunCli(args + " --threads 2"); }

constexpr const char* kTinyConfig = R"({
  "output_mode": "pts3d", "head_type": "linear",
  "depth_mode": ["exp", -Infinity, Infinity], "conf_mode": ["exp", 1, Infinity],
  "enc_embed_dim": 64, "enc_depth": 2, "enc_num_heads": 2,
  "dec_embed_dim": 48, "dec_depth": 2, "dec_num_heads": 2, "mlp_ratio": 4,
  "img_size": [48, 64], "patch_size": 16, "pos_embed": "RoPE100", "landscape_only": false
})";

TEST(TrainCli, TrainsThenTheDemoRunsWithTheResult) {
  TEST3R_REQUIRE_CLI();
  const std::string dir = testing::MakeTempDir("train_cli");
  WriteFileAtomic(dir + "/tiny.json", kTinyConfig);
  CliResult r = Cli("synth --out " + dir + "/data --scenes 2 --views 3 --width 64 --height 48");
  ASSERT_EQ(r.rc, 0) << r.err;
  r = Cli("train --data " + dir + "/data --config " + dir + "/tiny.json --out " + dir +
          "/model --steps 4 --batch 2 --warmup 1 --save-every 2");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("2 scenes, 6 views, 64x48"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("trained steps 1..4"), std::string::npos) << r.out;
  for (const char* f : {"model.safetensors", "config.json", "loss.csv", "loss.png"})
    EXPECT_TRUE(fs::exists(dir + "/model/" + f)) << f;

  // The demo renders its two held-out scenes (in the training domain, then shifted) at the
  // model's input size, reconstructs each three times, scores every run and writes every
  // reconstruction, one comparison page per scene and an index linking both.
  r = Cli("demo --weights " + dir + "/model --out " + dir + "/demo --views 3 " +
          "--ttt-epochs 1 --prompt-length 4 --max-triplets 6");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("in-domain scene: 3 views 64x48, style mixed, focal 0.7-1.1"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("shifted scene: 3 views 64x48, style pastel, focal 1.2-1.6"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("Acc"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("DUSt3R + Test3R "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("DUSt3R + Test3R-S"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("AbsRel   d<1.25"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("constant depth"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("open " + dir + "/demo/index.html for both scenes"), std::string::npos)
      << r.out;
  for (const char* scene : {"in_domain", "shifted"}) {
    for (const char* f : {"dust3r/scene.ply", "dust3r/scene.glb", "dust3r/cameras.json",
                          "test3r/scene.ply", "test3r/cameras.json", "test3r_s/scene.glb",
                          "index.html", "dust3r/viewer.html", "test3r_s/viewer.html"})
      EXPECT_TRUE(fs::exists(dir + "/demo/" + scene + "/" + f)) << scene << "/" << f;
  }
  std::ifstream index(dir + "/demo/index.html");
  const std::string links((std::istreambuf_iterator<char>(index)), {});
  EXPECT_NE(links.find("href=\"in_domain/index.html\""), std::string::npos) << links;
  EXPECT_NE(links.find("href=\"shifted/index.html\""), std::string::npos) << links;

  // convert: the trained weights as float16, loadable; no silent overwrite.
  r = RunCli("convert --weights " + dir + "/model --out " + dir + "/half --half");
  ASSERT_EQ(r.rc, 0) << r.err;
  r = RunCli("inspect --weights " + dir + "/half");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("dtype:        F16"), std::string::npos) << r.out;
  r = RunCli("convert --weights " + dir + "/model --out " + dir + "/half");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("--out " + dir + "/half: model.safetensors exists: pass --overwrite"),
            std::string::npos)
      << r.err;

  // One scene, its preset overridden (here into the in-domain scene above, which this barely
  // trained model predicts finitely): no index.
  r = Cli("demo --weights " + dir + "/model --out " + dir + "/demo1 --views 3 --scenes shifted " +
          "--scene-seed 4243 --style mixed --focal-range 0.7,1.1 --ttt-epochs 1 " +
          "--prompt-length 4 --max-triplets 6 --no-viewer");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("shifted scene: 3 views 64x48, style mixed, focal 0.7-1.1 image widths, "
                       "seed 4243"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("in-domain scene"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir + "/demo1/index.html"));

  // Bad input: one line naming the problem, nothing written.
  r = Cli("train --data " + dir + "/missing --config " + dir + "/tiny.json --out " + dir + "/bad");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find(dir + "/missing"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/bad/model.safetensors"));
  r = Cli("train --data " + dir + "/data --out " + dir + "/bad");
  EXPECT_NE(r.err.find("exactly one of --config and --init"), std::string::npos) << r.err;
  // fp16 has no CPU kernels; an empty dataset folder; a patch size that does not divide img_size.
  fs::create_directories(dir + "/empty");
  std::string bad_patch = kTinyConfig;
  bad_patch.replace(bad_patch.find("\"patch_size\": 16"), 16, "\"patch_size\": 12");
  WriteFileAtomic(dir + "/patch12.json", bad_patch);
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"--data " + dir + "/data --config " + dir + "/tiny.json --dtype fp16", "fp16"},
           {"--data " + dir + "/empty --config " + dir + "/tiny.json", dir + "/empty"},
           {"--data " + dir + "/data --config " + dir + "/patch12.json",
            "img_size 48x64 is not a positive multiple of patch_size 12"}}) {
    r = Cli("train " + args + " --out " + dir + "/bad --steps 1");
    EXPECT_NE(r.rc, 0) << args;
    EXPECT_NE(r.err.find(message), std::string::npos) << args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(dir + "/bad")) << args;
  }
  // A damaged checkpoint to resume from: the file is named, not LibTorch's zip reader.
  for (const char* damage : {"state", "optimizer"}) {
    const std::string copy = dir + "/damaged_" + damage;
    fs::copy(dir + "/model", copy, fs::copy_options::recursive);
    const std::string checkpoint = copy + "/checkpoint-00000004";
    if (std::string(damage) == "state")
      WriteFileAtomic(checkpoint + "/trainer_state.json",
                      "{\"step\": 1000000000000, \"rng\": \"1\"}");
    else
      fs::resize_file(checkpoint + "/optimizer.pt", 1000);
    r = Cli("train --data " + dir + "/data --config " + dir + "/tiny.json --out " + copy +
            " --steps 8 --resume");
    EXPECT_NE(r.rc, 0) << damage;
    EXPECT_NE(
        r.err.find(checkpoint + (std::string(damage) == "state" ? "/trainer_state.json: step"
                                                                : "/optimizer.pt: not a complete")),
        std::string::npos)
        << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  r = RunCli("view " + dir + "/demo");
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("/demo/index.html"), std::string::npos) << r.out;
  r = RunCli("view " + dir + "/demo/shifted/test3r");
  EXPECT_NE(r.out.find("/demo/shifted/test3r/viewer.html"), std::string::npos) << r.out;
  r = RunCli("view " + dir + "/data");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("no viewer.html"), std::string::npos) << r.err;
  r = Cli("demo --weights " + dir + "/nothing --out " + dir + "/demo2");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find(dir + "/nothing"), std::string::npos) << r.err;
  fs::remove_all(dir);
}

// The complete checkpoint folders of a training output (not a killed save's staging folders).
std::vector<std::string> CheckpointFolders(const std::string& out) {
  std::vector<std::string> names;
  if (!fs::exists(out)) return names;
  for (const auto& e : fs::directory_iterator(out)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("checkpoint-", 0) == 0 && name.find(".tmp") == std::string::npos)
      names.push_back(name);
  }
  std::sort(names.begin(), names.end());
  return names;
}

// The loss log without its seconds column (wall time differs between runs).
std::string LossesOf(const std::string& csv_path) {
  std::istringstream in(ReadFile(csv_path));
  std::string line, kept;
  while (std::getline(in, line)) kept += line.substr(0, line.rfind(',')) + '\n';
  return kept;
}

// A training run killed at any rename (each file a checkpoint writes, and the checkpoint folder
// itself) and resumed gives the same bits as the run that was never interrupted: checkpoints are
// whole or absent. The kill comes from strace's fault injection, as a user's kill -9 would.
TEST(TrainCli, ResumeAfterAKillAtAnyRenameGivesTheUninterruptedBits) {
  TEST3R_REQUIRE_CLI();
  if (std::system("strace -V >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "no strace on PATH (scripts/setup.sh installs it)";
  const std::string dir = testing::MakeTempDir("train_kill");
  WriteFileAtomic(dir + "/tiny.json", kTinyConfig);
  ASSERT_EQ(Cli("synth --out " + dir + "/data --scenes 2 --views 3 --width 64 --height 48").rc, 0);
  const std::string train = "train --data " + dir + "/data --config " + dir +
                            "/tiny.json --steps 4 --batch 2 --warmup 1 --save-every 2 --out ";
  // The uninterrupted run, traced to count its renames.
  const std::string trace = dir + "/renames.txt";
  CliResult r = RunCliUnder("strace -f -qq -o " + trace + " -e trace=rename,renameat,renameat2",
                            train + dir + "/ref --threads 2");
  ASSERT_EQ(r.rc, 0) << r.err;
  std::istringstream lines(ReadFile(trace));
  std::string line, syscall;
  int renames = 0;
  while (std::getline(lines, line)) {
    const size_t at = line.find("rename");
    if (at == std::string::npos) continue;
    const std::string name = line.substr(at, line.find('(', at) - at);
    if (!syscall.empty()) {
      ASSERT_EQ(name, syscall) << "one rename call everywhere";
    }
    syscall = name;
    ++renames;
  }
  ASSERT_GE(renames, 10) << "two checkpoints of several files each";
  const std::string ref_weights = ReadFile(dir + "/ref/model.safetensors");
  const std::string ref_losses = LossesOf(dir + "/ref/loss.csv");
  for (int k = 1; k <= renames; ++k) {
    const std::string out = dir + "/kill" + std::to_string(k);
    r = RunCliUnder("strace -f -qq -o /dev/null -e trace=" + syscall + " -e inject=" + syscall +
                        ":signal=KILL:when=" + std::to_string(k),
                    train + out + " --threads 2");
    EXPECT_NE(r.rc, 0) << "rename " << k << " was not interrupted";
    // Killed before the first checkpoint: nothing to resume, the user starts again.
    const bool committed = !CheckpointFolders(out).empty();
    r = Cli(train + out + (committed ? " --resume" : ""));
    ASSERT_EQ(r.rc, 0) << "after a kill at rename " << k << ": " << r.err;
    EXPECT_EQ(ReadFile(out + "/model.safetensors"), ref_weights) << "kill at rename " << k;
    EXPECT_EQ(LossesOf(out + "/loss.csv"), ref_losses) << "kill at rename " << k;
    EXPECT_EQ(CheckpointFolders(out), std::vector<std::string>{"checkpoint-00000004"})
        << "kill at rename " << k;
    fs::remove_all(out);
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace test3r::train
