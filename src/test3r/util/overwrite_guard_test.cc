#include "test3r/util/overwrite_guard.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace test3r {
namespace {

namespace fs = std::filesystem;

TEST(OverwriteGuard, RefusesAnInputUnderAnySpelling) {
  const std::string dir = testing::MakeTempDir("t3guard");
  WriteFileAtomic(dir + "/photo.png", "x");
  WriteFileAtomic(dir + "/other.png", "y");
  fs::create_symlink(dir + "/photo.png", dir + "/link.png");
  fs::create_hard_link(dir + "/photo.png", dir + "/hard.png");
  const std::vector<std::string> inputs = {dir + "/photo.png"};
  for (const std::string& out : {dir + "/photo.png", dir + "/./photo.png",
                                 dir + "/../" + fs::path(dir).filename().string() + "/photo.png",
                                 dir + "/link.png", dir + "/hard.png"}) {
    try {
      CheckNotAnInput(out, inputs, "--save-pairs");
      ADD_FAILURE() << out << " was accepted";
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("--save-pairs " + out), std::string::npos) << m;
      EXPECT_NE(m.find("is an input"), std::string::npos) << m;
    }
  }
  EXPECT_NO_THROW(CheckNotAnInput(dir + "/other.png", inputs, "--out"));
  EXPECT_NO_THROW(CheckNotAnInput(dir + "/new.png", inputs, "--out"));
  EXPECT_NO_THROW(CheckNotAnInput(dir + "/photo.png", {dir + "/missing.png", ""}, "--out"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace test3r
