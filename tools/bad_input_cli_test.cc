// Bad input, table-driven: every case must exit non-zero with one stderr line naming the file or
// value, and leave no output behind.

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli_testing.h"
#include "test3r/io/json.h"
#include "test3r/io/safetensors.h"
#include "test3r/model/prompts.h"
#include "test3r/model/weights.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::cli::testing {
namespace {

struct BadInput {
  std::string name;
  std::string args;  // with {D} for the test folder
  std::string fragment;
};

std::string Expand(std::string s, const std::string& dir) {
  for (size_t at = s.find("{D}"); at != std::string::npos; at = s.find("{D}"))
    s.replace(at, 3, dir);
  return s;
}

TEST(BadInputCli, EveryCaseFailsOnOneLineAndWritesNothing) {
  TEST3R_REQUIRE_CLI();
  const std::string dir = test3r::testing::MakeTempDir("bad_input_cli");
  const CliResult photos = RunCli("sample-images --out " + dir);
  ASSERT_EQ(photos.rc, 0) << photos.err;
  std::istringstream paths(photos.out);
  std::string path;
  for (const char* name : {"/a.png", "/b.png"}) {
    ASSERT_TRUE(std::getline(paths, path)) << photos.out;
    fs::rename(path, dir + name);
  }
  WriteFileAtomic(dir + "/empty.png", "");
  WriteFileAtomic(dir + "/header_only.png", "\x89PNG\r\n\x1a\n");
  WriteFileAtomic(dir + "/afile", "x");
  fs::create_directories(dir + "/adir");
  fs::create_directories(dir + "/weights");
  WriteFileAtomic(dir + "/weights/model.safetensors", "\x10\x00\x00\x00\x00\x00\x00\x00{\"a\":");
  fs::copy_file(SourceFile("configs/test3r_small.json"), dir + "/weights/config.json");

  const std::string small_config = SourceFile("configs/test3r_small.json");
  // A checkpoint whose config.json describes another architecture (a narrower encoder).
  model::Dust3r net = model::RandomModel(model::ReadConfigFile(small_config));
  model::SaveModel(net, dir + "/other_arch");
  nlohmann::json narrower = io::ReadJsonFile(small_config);
  narrower["enc_embed_dim"] = 96;
  WriteFileAtomic(dir + "/other_arch/config.json", io::DumpJsonWithInfinity(narrower));
  // Prompts for another embedding width.
  model::SavePrompts(
      dir + "/wide_prompts.safetensors",
      model::ZeroPrompts(net->config().enc_depth, 64, 4, model::PromptVariant::kDeep));
  // 57 bytes declaring a 100000 x 100000 PNG, a 1 x 1 image, and an animated GIF's header.
  std::string huge("\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR\0\x01\x86\xa0\0\x01\x86\xa0\x08\x02\0\0\0", 29);
  WriteFileAtomic(dir + "/huge.png", huge + std::string(28, '\0'));
  WriteFileAtomic(dir + "/anim.gif",
                  std::string("GIF89a\x01\0\x01\0\0\0\0!\xff\x0bNETSCAPE2.0", 27));
  // A valid 1x1 PNG: smaller than one 16x16 patch (it gave a scene of 0 points with exit 0).
  ASSERT_TRUE(cv::imwrite(dir + "/tiny.png", cv::Mat(1, 1, CV_8UC3, cv::Scalar(10, 200, 30))));

  const std::string model = "--random-init " + small_config + " --threads 1 ";
  const std::string pair = " {D}/a.png {D}/b.png ";
  // A pairs file (reconstruct --save-pairs) with one NaN in a pointmap.
  const CliResult saved = RunCli(Expand("reconstruct " + model + pair + "--niter 1 --no-viewer " +
                                            "--save-pairs {D}/pairs.safetensors --out {D}/good",
                                        dir));
  ASSERT_EQ(saved.rc, 0) << saved.err;
  {
    io::TensorFile pairs = io::LoadSafetensors(dir + "/pairs.safetensors");
    std::map<std::string, at::Tensor> tensors;
    for (const auto& [name, t] : pairs.tensors) tensors[name] = t.clone();
    const auto pts = tensors.lower_bound("pred1.pts3d");
    ASSERT_TRUE(pts != tensors.end() && pts->first.rfind("pred1.pts3d", 0) == 0)
        << "pairs file layout changed";
    pts->second.view(-1)[5] = std::nan("");
    io::SaveSafetensors(dir + "/nan_pairs.safetensors", tensors, pairs.metadata);
  }
  const std::vector<BadInput> cases = {
      {"missing image", "infer " + model + "{D}/missing.png {D}/b.png --out {D}/out",
       "{D}/missing.png"},
      {"directory as image", "infer " + model + "{D}/adir {D}/b.png --out {D}/out", "{D}/adir"},
      {"empty image", "infer " + model + "{D}/empty.png {D}/b.png --out {D}/out", "{D}/empty.png"},
      {"image with a header only", "infer " + model + "{D}/header_only.png {D}/b.png --out {D}/out",
       "{D}/header_only.png"},
      {"truncated checkpoint", "infer --weights {D}/weights" + pair + "--out {D}/out",
       "{D}/weights"},
      {"negative --niter", "reconstruct " + model + pair + "--niter -1 --out {D}/out",
       "--niter -1"},
      {"zero --lr", "reconstruct " + model + pair + "--lr 0 --out {D}/out", "--lr 0"},
      {"non-numeric --niter", "reconstruct " + model + pair + "--niter abc --out {D}/out",
       "--niter"},
      {"--prompt-length 0", "tune " + model + pair + "--prompt-length 0 --out {D}/out",
       "--prompt-length 0"},
      {"tune on one image", "tune " + model + "{D}/a.png --out {D}/out", "at least two images"},
      {"--ttt on one image", "reconstruct " + model + "{D}/a.png --ttt --out {D}/out",
       "at least two images"},
      {"--shard 3/2",
       "eval " + model + "--dataset synthetic --root {D}/adir --out {D}/out --shard 3/2",
       "--shard 3/2"},
      {"existing file as --out", "reconstruct " + model + pair + "--out {D}/afile", "{D}/afile"},
      {"--out inside a file", "reconstruct " + model + pair + "--out {D}/afile/out", "{D}/afile"},
      {"checkpoint of another architecture",
       "infer --weights {D}/other_arch" + pair + "--out {D}/out", "wrong shape"},
      {"prompts of another width",
       "infer " + model + pair + "--load-prompts {D}/wide_prompts.safetensors --out {D}/out",
       "{D}/wide_prompts.safetensors"},
      {"huge image header", "infer " + model + "{D}/huge.png {D}/b.png --out {D}/out",
       "{D}/huge.png"},
      {"animated GIF", "infer " + model + "{D}/anim.gif {D}/b.png --out {D}/out", "{D}/anim.gif"},
      {"NaN in a pairs file", "align --pairs {D}/nan_pairs.safetensors --out {D}/out",
       "{D}/nan_pairs.safetensors"},
      {"--scene-graph swin-100",
       "reconstruct " + model + pair + "--scene-graph swin-100 --out {D}/out",
       "--scene-graph swin-100: pairs image"},
      {"--pair-storage fp8", "reconstruct " + model + pair + "--pair-storage fp8 --out {D}/out",
       "--pair-storage fp8: expected compact or float32"},
      {"bench-scene --curve 2", "bench-scene " + model + "--skip-inference --skip-ga --curve 2",
       "--curve 2: expected a number of views in [3, 1000]"},
      {"bench-scene --curve 8x", "bench-scene " + model + "--skip-inference --skip-ga --curve 8x",
       "--curve 8x: expected a number of views"},
      {"bench-scene --curve-graph",
       "bench-scene " + model + "--skip-inference --skip-ga --curve 8 --curve-graph bogus",
       "--curve-graph bogus"},
      {"bench-scene --pair-storage", "bench-scene " + model + "--skip-inference --pair-storage f8",
       "--pair-storage f8: expected compact or float32"},
      {"--pair-storage on align",
       "align --pairs {D}/pairs.safetensors --pair-storage half --out {D}/out",
       "--pair-storage half: expected compact or float32"},
      {"--focal nan", "reconstruct " + model + pair + "--focal nan --out {D}/out", "--focal nan"},
      {"--lr inf", "reconstruct " + model + pair + "--lr inf --out {D}/out", "--lr inf"},
      {"--size 8192", "infer " + model + pair + "--size 8192 --out {D}/out", "--size 8192"},
      {"--prompt-length 1000000", "tune " + model + pair + "--prompt-length 1000000 --out {D}/out",
       "--prompt-length 1000000"},
      {"--ttt-epochs 0", "reconstruct " + model + pair + "--ttt --ttt-epochs 0 --out {D}/out",
       "--ttt-epochs 0"},
      {"--ttt-memory bogus",
       "reconstruct " + model + pair + "--ttt --ttt-memory bogus --out {D}/out",
       "--ttt-memory bogus: expected low or fast"},
      {"negative --warmup", "train --data {D}/adir --out {D}/out --warmup -5", "--warmup -5"},
      {"bench --iters 0", "bench " + model + "--iters 0", "--iters 0"},
      {"bench-scene --ga 100000:complete", "bench-scene --skip-inference --ga 100000:complete",
       "100000:complete"},
      {"synth --antialias 0", "synth --out {D}/out --antialias 0", "--antialias 0"},
      {"demo --views 1", "demo --out {D}/out --views 1", "--views 1"},
      {"demo --scenes bogus", "demo --out {D}/out --scenes bogus", "bogus"},
      {"demo --style bogus", "demo --out {D}/out --style bogus", "bogus"},
      {"1x1 image", "reconstruct " + model + "{D}/a.png {D}/tiny.png --out {D}/out",
       "image {D}/tiny.png (1x1): smaller than one 16x16 patch"},
      {"--viewer-points 0", "reconstruct " + model + pair + "--viewer-points 0 --out {D}/out",
       "--viewer-points 0: must be in [1, "},
      {"demo --viewer-points 0", "demo --out {D}/out --viewer-points 0", "--viewer-points 0"},
      {"--mesh-voxel -1", "reconstruct " + model + pair + "--mesh --mesh-voxel -1 --out {D}/out",
       "--mesh-voxel -1: must be in [0, "},
      {"--save-pairs onto an existing file",
       "reconstruct " + model + pair + "--save-pairs {D}/afile --out {D}/out",
       "--save-pairs {D}/afile: the file exists: pass --overwrite to replace it"},
  };
  for (const BadInput& c : cases) {
    SCOPED_TRACE(c.name);
    const CliResult r = RunCli(Expand(c.args, dir));
    ExpectOneLineError(r, Expand(c.fragment, dir));
    EXPECT_NE(r.rc, -1) << "killed by a signal";
    EXPECT_FALSE(fs::exists(dir + "/out")) << "an output was written";
  }
  {
    // Found only after the alignment (the voxel is checked against the scene's extent): the error
    // is the last line, after the progress lines, and the run writes nothing.
    SCOPED_TRACE("--mesh-voxel too large");
    const CliResult r = RunCli(Expand(
        "reconstruct " + model + pair + "--niter 2 --mesh --mesh-voxel 1e8 --out {D}/out", dir));
    EXPECT_NE(r.rc, 0);
    const std::string last = r.err.substr(r.err.rfind('\n', r.err.size() - 2) + 1);
    EXPECT_EQ(last.rfind("test3r: error: --mesh-voxel 1e+08 is too large for the scene", 0), 0u)
        << r.err;
    EXPECT_FALSE(fs::exists(dir + "/out")) << "an output was written";
  }
  EXPECT_EQ(ReadFile(dir + "/afile"), "x");  // --save-pairs did not replace it
  fs::remove_all(dir);
}

}  // namespace
}  // namespace test3r::cli::testing
