// Bad input, table-driven: every case must exit non-zero with one stderr line naming the file or
// value, and leave no output behind.

#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "cli_testing.h"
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

  const std::string model =
      "--random-init " + SourceFile("configs/test3r_small.json") + " --threads 1 ";
  const std::string pair = " {D}/a.png {D}/b.png ";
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
  };
  for (const BadInput& c : cases) {
    SCOPED_TRACE(c.name);
    const CliResult r = RunCli(Expand(c.args, dir));
    ExpectOneLineError(r, Expand(c.fragment, dir));
    EXPECT_NE(r.rc, -1) << "killed by a signal";
    EXPECT_FALSE(fs::exists(dir + "/out")) << "an output was written";
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace test3r::cli::testing
