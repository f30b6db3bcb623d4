// End-to-end checks of the test3r command line: bad input gives one line naming the file or value,
// a non-zero exit, and no half-written output.

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "cli_testing.h"
#include "test3r/io/npy.h"
#include "test3r/io/safetensors.h"
#include "test3r/model/weights.h"
#include "test3r/util/cpu.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace {

using namespace test3r::cli::testing;  // NOLINT

class CliWeights : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test3r::testing::MakeTempDir("t3w");
    auto model = test3r::model::RandomModel(test3r::model::ReadConfigFile(SmallConfig()));
    test3r::model::SaveModel(model, dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string weights() const { return dir_ + "/model.safetensors"; }
  void Overwrite(const std::string& bytes) { test3r::WriteFileAtomic(weights(), bytes); }
  std::string dir_;
};

TEST_F(CliWeights, InspectPrintsTheArchitecture) {
  CliResult r = RunCli("inspect --weights " + dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("encoder ViT 192d x 4"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(24576)"), std::string::npos) << r.out;
}

TEST_F(CliWeights, TruncatedFile) {
  std::string bytes = test3r::ReadFile(weights());
  Overwrite(bytes.substr(0, bytes.size() / 2));
  ExpectOneLineError(RunCli("inspect --weights " + dir_), weights());
}

TEST_F(CliWeights, HeaderLengthPastEnd) {
  std::string bytes = test3r::ReadFile(weights());
  bytes[5] = 0x7f;
  Overwrite(bytes);
  ExpectOneLineError(RunCli("inspect --weights " + dir_), "runs past the end of the file");
}

TEST_F(CliWeights, GarbageHeaderJson) {
  std::string bytes = test3r::ReadFile(weights());
  bytes[8] = '#';
  Overwrite(bytes);
  ExpectOneLineError(RunCli("inspect --weights " + dir_), "not valid JSON");
}

TEST_F(CliWeights, WrongDtype) {
  std::string bytes = test3r::ReadFile(weights());
  const size_t pos = bytes.find("\"F32\"");
  bytes.replace(pos, 5, "\"I32\"");
  Overwrite(bytes);
  ExpectOneLineError(RunCli("inspect --weights " + dir_), "unsupported dtype \"I32\"");
}

// One Inf in a checkpoint is refused where it is read, naming the tensor and the index, instead
// of giving NaN pointmaps and cameras.
TEST_F(CliWeights, NonFiniteWeightsNameTheTensorAndIndex) {
  auto file = test3r::io::LoadSafetensors(weights());
  std::map<std::string, at::Tensor> tensors(file.tensors.begin(), file.tensors.end());
  for (auto& [k, v] : tensors) v = v.clone();
  tensors["enc_norm.weight"][3] = std::numeric_limits<float>::infinity();
  test3r::io::SaveSafetensors(weights(), tensors);
  ExpectOneLineError(RunCli("inspect --weights " + dir_),
                     weights() + ": tensor enc_norm.weight: non-finite value inf at index [3]");
}

TEST_F(CliWeights, ShapeOffsetMismatch) {
  auto file = test3r::io::LoadSafetensors(weights());
  std::map<std::string, at::Tensor> tensors(file.tensors.begin(), file.tensors.end());
  for (auto& [k, v] : tensors) v = v.clone();
  tensors["enc_norm.bias"] = torch::zeros({7});
  test3r::io::SaveSafetensors(weights(), tensors);
  ExpectOneLineError(RunCli("inspect --weights " + dir_), "enc_norm.bias [7]");
  std::string bytes = test3r::ReadFile(weights());
  const size_t pos = bytes.find("[7]");
  bytes.replace(pos, 3, "[9]");
  Overwrite(bytes);
  ExpectOneLineError(RunCli("inspect --weights " + dir_),
                     "'enc_norm.bias' holds 28 bytes but its shape and dtype need 36");
}

TEST_F(CliWeights, MissingAndUnexpectedTensors) {
  auto file = test3r::io::LoadSafetensors(weights());
  std::map<std::string, at::Tensor> tensors;
  for (auto& [k, v] : file.tensors) tensors.emplace(k, v.clone());
  tensors.erase("dec_norm.weight");
  test3r::io::SaveSafetensors(weights(), tensors);
  ExpectOneLineError(RunCli("inspect --weights " + dir_), "missing tensors: dec_norm.weight");
  tensors["dec_norm.weight"] = torch::ones({128});
  tensors["prompts"] = torch::zeros({4, 2, 192});
  test3r::io::SaveSafetensors(weights(), tensors);
  ExpectOneLineError(RunCli("inspect --weights " + dir_), "unexpected tensors: prompts");
}

TEST_F(CliWeights, GarbageConfig) {
  test3r::WriteFileAtomic(dir_ + "/config.json", "{\"enc_depth\": [");
  ExpectOneLineError(RunCli("inspect --weights " + dir_), dir_ + "/config.json");
}

TEST(Cli, MissingWeights) {
  ExpectOneLineError(RunCli("inspect --weights /no/such/model"), "/no/such/model");
}

// The bench --json contract (issue 12): one JSON object on stdout with these keys.
TEST(Cli, BenchJsonHasTheContractKeys) {
  TEST3R_REQUIRE_CLI();
  const CliResult r = RunCli("bench --dtype fp32 --random-init " + SmallConfig() +
                             " --size 64 --iters 1 --ttt --prompt-length 2 --threads 1 --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  for (const char* key :
       {"pair_seconds", "ttt_step_seconds", "naive_ttt_step_seconds", "matmul_gflops_fp32",
        "matmul_gflops_bf16", "pair_peak_rss_mb", "ttt_peak_rss_mb", "ttt_fast_step_seconds",
        "ttt_fast_peak_rss_mb", "naive_ttt_peak_rss_mb", "attention_seconds", "attention_gflop",
        "pair_gflop"}) {
    ASSERT_TRUE(j.contains(key)) << key;
    EXPECT_GT(j.at(key).get<double>(), 0) << key;
  }
  EXPECT_EQ(j.at("dtype"), "fp32");
  EXPECT_EQ(j.at("bf16_flop_share").get<double>(), 0.0);
  EXPECT_FALSE(j.at("cpu").at("model").get<std::string>().empty());
  EXPECT_TRUE(j.at("cpu").contains("flags"));
  // The LibTorch the numbers were measured on: the version this binary was compiled against.
  const std::string version =
      std::to_string(TORCH_VERSION_MAJOR) + "." + std::to_string(TORCH_VERSION_MINOR) + ".";
  EXPECT_EQ(j.at("libtorch").at("version").get<std::string>().rfind(version, 0), 0u) << j;
  EXPECT_NE(j.at("libtorch").at("blas"), "unknown") << j;
}

// Under bf16 bench gives the share of the pair's FLOPs on bf16 operands (issue 23): the
// blocks', and with bf16-all the heads' too; the embeddings, which the small config's few
// channels make a large part of, stay float32.
TEST(Cli, BenchBf16GivesTheShareOfItsFlops) {
  TEST3R_REQUIRE_CLI();
  std::vector<double> shares;
  for (const char* dtype : {"bf16", "bf16-all"}) {
    const CliResult r = RunCli(std::string("bench --dtype ") + dtype + " --random-init " +
                               SmallConfig() + " --size 64 --iters 1 --threads 1 --json");
    ASSERT_EQ(r.rc, 0) << r.err;
    const nlohmann::json j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j.at("dtype"), dtype);
    shares.push_back(j.at("bf16_flop_share").get<double>());
    EXPECT_GT(shares.back(), 0.5) << dtype;
    EXPECT_LT(shares.back(), 1.0) << dtype;
    EXPECT_GT(j.at("bf16_attention_flop_share").get<double>(), 0.0) << dtype;
  }
  EXPECT_GT(shares[1], shares[0]);
  const CliResult text =
      RunCli("bench --dtype bf16-all --random-init " + SmallConfig() + " --size 64 --iters 1");
  ASSERT_EQ(text.rc, 0) << text.err;
  EXPECT_NE(text.out.find("of the pair's GFLOP"), std::string::npos) << text.out;
}

TEST(Cli, VersionNamesTheLibTorchAndItsBlas) {
  TEST3R_REQUIRE_CLI();
  const CliResult r = RunCli("--version");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(r.out.rfind("test3r ", 0), 0u) << r.out;
  EXPECT_NE(r.out.find("LibTorch " + std::to_string(TORCH_VERSION_MAJOR) + "." +
                       std::to_string(TORCH_VERSION_MINOR) + "."),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("(BLAS "), std::string::npos) << r.out;
}

// --dtype auto (the default of inference, Test3R and alignment commands) picks bf16 only where
// the CPU has native bf16, and says which it chose.
TEST(Cli, DtypeAutoIsPrintedAndFollowsTheCpu) {
  TEST3R_REQUIRE_CLI();
  const CliResult r =
      RunCli("bench --random-init " + SmallConfig() + " --size 64 --iters 1 --threads 1 --json");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out).at("dtype"),
            test3r::HostCpu().NativeBf16() ? "bf16" : "fp32");
  const CliResult text = RunCli("bench --random-init " + SmallConfig() + " --size 64 --iters 1");
  ASSERT_EQ(text.rc, 0) << text.err;
  EXPECT_NE(text.out.find(std::string("dtype ") +
                          (test3r::HostCpu().NativeBf16() ? "bf16" : "fp32") + " (auto: "),
            std::string::npos)
      << text.out;
  const CliResult help = RunCli("reconstruct --help");
  EXPECT_NE(help.out.find("--dtype TEXT=auto"), std::string::npos) << help.out;
  EXPECT_NE(RunCli("train --help").out.find("--dtype TEXT=fp32"), std::string::npos);
}

class CliInfer : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test3r::testing::MakeTempDir("t3infer");
    ASSERT_EQ(RunCli("sample-images --out " + dir_ + "/img").rc, 0);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Images() const { return dir_ + "/img/view1.png " + dir_ + "/img/view2.png"; }
  std::string dir_;
};

TEST_F(CliInfer, WritesPointmapsOfTheExpectedShape) {
  CliResult r = RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                       " --out " + dir_ + "/out --threads 2");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("encoder"), std::string::npos);
  at::Tensor pts = test3r::io::LoadNpy(dir_ + "/out/pts3d_2.npy");
  at::Tensor conf = test3r::io::LoadNpy(dir_ + "/out/conf_1.npy");
  EXPECT_EQ(pts.sizes(), (std::vector<int64_t>{384, 512, 3}));
  EXPECT_EQ(conf.sizes(), (std::vector<int64_t>{384, 512}));
  EXPECT_GE(conf.min().item<float>(), 1.0f);
  EXPECT_TRUE(fs::exists(dir_ + "/out/preview.ply"));

  CliResult small = RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                           " --size 224 --out " + dir_ + "/o224");
  ASSERT_EQ(small.rc, 0) << small.err;
  EXPECT_EQ(test3r::io::LoadNpy(dir_ + "/o224/pts3d_1.npy").sizes(),
            (std::vector<int64_t>{224, 224, 3}));
}

TEST_F(CliInfer, BadInputsFailCleanly) {
  const std::string out = dir_ + "/bad";
  ExpectOneLineError(RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + dir_ +
                            "/img/view1.png " + dir_ + "/img/missing.jpg --out " + out),
                     "missing.jpg");
  EXPECT_FALSE(fs::exists(out + "/pts3d_1.npy"));
  test3r::WriteFileAtomic(dir_ + "/garbage.png", "not an image");
  ExpectOneLineError(RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + dir_ +
                            "/garbage.png " + dir_ + "/img/view2.png --out " + out),
                     "garbage.png");
  ExpectOneLineError(RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                            " --size 300 --out " + out),
                     "--size 300");
  ExpectOneLineError(RunCli("infer --random-init " + SmallConfig() + " " + Images() +
                            " --dtype fp16 --out " + out),
                     "fp16 is not available on CPU");
  ExpectOneLineError(RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                            " --device tpu --out " + out),
                     "--device tpu");
  EXPECT_FALSE(fs::exists(out + "/pts3d_1.npy"));
}

// The network input follows the model: its own size by default (128x96 for a 128 model), any
// multiple of its patch size as the long side, 224 as upstream's square crop.
TEST_F(CliInfer, TheModelDecidesTheInputSize) {
  const std::string small =
      " --dtype fp32 --random-init " + SourceFile("configs/test3r_small.json") + " ";
  CliResult r = RunCli("infer" + small + Images() + " --threads 2 --out " + dir_ + "/native");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(test3r::io::LoadNpy(dir_ + "/native/pts3d_1.npy").sizes(),
            (std::vector<int64_t>{96, 128, 3}));
  r = RunCli("infer" + small + Images() + " --size 128 --threads 2 --out " + dir_ + "/s128");
  ASSERT_EQ(r.rc, 0) << r.err;
  r = RunCli("infer" + small + Images() + " --size 160 --threads 2 --out " + dir_ + "/s160");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(test3r::io::LoadNpy(dir_ + "/s160/pts3d_1.npy").sizes(),
            (std::vector<int64_t>{112, 160, 3}));
  ExpectOneLineError(RunCli("infer" + small + Images() + " --size 48 --out " + dir_ + "/s48"),
                     "--size 48: expected 224 (square crop) or a long side that is a multiple of "
                     "the model's patch size 16 from 64 to 2048");
  ExpectOneLineError(RunCli("reconstruct" + small + Images() + " --size 100 --out " + dir_ + "/r"),
                     "--size 100");
  EXPECT_FALSE(fs::exists(dir_ + "/s48"));
  EXPECT_FALSE(fs::exists(dir_ + "/r"));
}

// Library errors name the option in library terms; every command reports its own flag.
TEST_F(CliInfer, OptionErrorsNameTheFlagTheUserTyped) {
  const std::string model = " --dtype fp32 --random-init " + SmallConfig() + " ";
  ExpectOneLineError(RunCli("tune" + model + Images() + " --lr 0 --out " + dir_ + "/p.safetensors"),
                     "--lr 0: must be in (0, 1]");
  ExpectOneLineError(
      RunCli("reconstruct" + model + Images() + " --ttt --ttt-lr 0 --out " + dir_ + "/r1"),
      "--ttt-lr 0: must be in (0, 1]");
  ExpectOneLineError(
      RunCli("reconstruct" + model + Images() + " --ttt --ttt-epochs 0 --out " + dir_ + "/r2"),
      "--ttt-epochs 0: must be in [1, 10000]");
  ExpectOneLineError(RunCli("reconstruct" + model + Images() + " --niter=-1 --out " + dir_ + "/r3"),
                     "--niter -1: must be in [0, 1000000]");
  ExpectOneLineError(
      RunCli("reconstruct" + model + Images() + " --batch-size 0 --out " + dir_ + "/r4"),
      "--batch-size 0: must be in [1, 1024]");
  ExpectOneLineError(
      RunCli("reconstruct" + model + Images() + " --scene-graph oneref-9 --out " + dir_ + "/r5"),
      "--scene-graph oneref-9");
  ExpectOneLineError(RunCli("bench" + model + "--iters 0"), "--iters 0: must be in [1, 1000]");
  for (const char* out : {"/p.safetensors", "/r1", "/r2", "/r3", "/r4", "/r5"})
    EXPECT_FALSE(fs::exists(dir_ + out)) << out;
}

TEST_F(CliInfer, Bf16RunsCloseToFp32) {
  ASSERT_EQ(RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                   " --size 224 --out " + dir_ + "/f32")
                .rc,
            0);
  CliResult r = RunCli("infer --random-init " + SmallConfig() + " " + Images() +
                       " --size 224 --dtype bf16 --out " + dir_ + "/bf16");
  ASSERT_EQ(r.rc, 0) << r.err;
  at::Tensor a = test3r::io::LoadNpy(dir_ + "/f32/pts3d_1.npy");
  at::Tensor b = test3r::io::LoadNpy(dir_ + "/bf16/pts3d_1.npy");
  EXPECT_LT((a - b).abs().max().item<float>(), 0.1f * a.abs().max().item<float>());
}

// --threads N fixes every thread pool the run uses (LibTorch's, OpenMP's, OpenBLAS's pthread
// pool), so the environment's thread counts change no bit of the output; the run with one BLAS
// thread and the run with two sum the matrix products in different orders when only LibTorch's
// count is set. --threads 0 follows OMP_NUM_THREADS, as PyTorch.
TEST_F(CliInfer, ThreadsFixesTheBitsWhateverTheEnvironmentSays) {
  const std::string args = "infer --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                           " --size 224 --threads 1 --out " + dir_;
  CliResult one = RunCliUnder("env OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1", args + "/env1");
  ASSERT_EQ(one.rc, 0) << one.err;
  CliResult two = RunCliUnder("env OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2", args + "/env2");
  ASSERT_EQ(two.rc, 0) << two.err;
  EXPECT_NE(one.out.find(", 1 threads"), std::string::npos) << one.out;
  EXPECT_NE(two.out.find(", 1 threads"), std::string::npos) << two.out;
  for (const char* name : {"pts3d_1.npy", "pts3d_2.npy", "conf_1.npy", "conf_2.npy"}) {
    EXPECT_EQ(test3r::ReadFile(dir_ + "/env1/" + name), test3r::ReadFile(dir_ + "/env2/" + name))
        << name;
  }
  CliResult follows = RunCliUnder("env OMP_NUM_THREADS=3",
                                  "infer --dtype fp32 --random-init " + SmallConfig() + " " +
                                      Images() + " --size 64 --out " + dir_ + "/env3");
  ASSERT_EQ(follows.rc, 0) << follows.err;
  EXPECT_NE(follows.out.find(", 3 threads"), std::string::npos) << follows.out;
  ExpectOneLineError(RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                            " --threads=-1 --out " + dir_ + "/neg"),
                     "--threads -1: must be in [0, 1024]");
  EXPECT_FALSE(fs::exists(dir_ + "/neg"));
}

}  // namespace

namespace {

TEST_F(CliInfer, TuneWritesPromptsThatInferLoads) {
  const std::string prompts = dir_ + "/prompts.safetensors";
  CliResult r = RunCli("tune --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                       " --size 224 --prompt-length 4 --lr 1e-3 --max-triplets 4 --out " + prompts);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("consistency |X1 - X2|"), std::string::npos) << r.out;
  auto file = test3r::io::LoadSafetensors(prompts);
  EXPECT_EQ(file.at("prompts").sizes(), (std::vector<int64_t>{4, 4, 192}));
  EXPECT_EQ(file.metadata.at("variant"), "deep");
  CliResult infer = RunCli("infer --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                           " --size 224 --load-prompts " + prompts + " --out " + dir_ + "/tuned");
  ASSERT_EQ(infer.rc, 0) << infer.err;
  ExpectOneLineError(RunCli("tune --dtype fp32 --random-init " + SmallConfig() + " " + Images() +
                            " --prompt-order sideways --out " + dir_ + "/x.safetensors"),
                     "prompt order 'sideways'");
  EXPECT_FALSE(fs::exists(dir_ + "/x.safetensors"));
}

}  // namespace
