#include "test3r/util/fs.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <string>

#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace test3r {
namespace {

namespace fs = std::filesystem;

std::string ErrorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(OutputPaths, CheckedWithoutCreatingAnything) {
  const std::string dir = testing::MakeTempDir("t3fs");
  EXPECT_EQ(ErrorOf([&] { CheckOutputDirectory(dir + "/a/b/c"); }), "");
  EXPECT_FALSE(fs::exists(dir + "/a"));
  WriteFileAtomic(dir + "/file", "x");
  EXPECT_NE(ErrorOf([&] { CheckOutputDirectory(dir + "/file"); }).find(dir + "/file"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { CheckOutputDirectory(dir + "/file/sub"); }).find(dir + "/file/sub"),
            std::string::npos);
  EXPECT_EQ(ErrorOf([&] { CheckOutputFile(dir + "/new.bin", "--out"); }), "");
  EXPECT_NE(ErrorOf([&] { CheckOutputFile(dir, "--out"); }).find("is a directory"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { CheckOutputFile(dir + "/none/x.bin", "--out"); }).find("no directory"),
            std::string::npos);
  fs::remove_all(dir);
}

TEST(OptionError, NamesTheOptionAndLetsFrontEndsSpellIt) {
  try {
    FailOption("align.niter", -3, "must be >= 0");
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_STREQ(e.what(), "align.niter -3: must be >= 0");
    EXPECT_EQ(e.option(), "align.niter");
    EXPECT_EQ(e.Message("--niter"), "--niter -3: must be >= 0");
  }
}

}  // namespace
}  // namespace test3r
