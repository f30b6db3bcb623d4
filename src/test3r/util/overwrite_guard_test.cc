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

// OutputFolder::Commit relies on this: an output path that reaches an input through a symlinked
// folder (OUT/depth -> the photos' folder) is the input.
TEST(OverwriteGuard, RefusesAnInputReachedThroughASymlinkedFolder) {
  const std::string dir = testing::MakeTempDir("t3guard");
  fs::create_directories(dir + "/photos");
  fs::create_directories(dir + "/out");
  WriteFileAtomic(dir + "/photos/000.png", "x");
  fs::create_directory_symlink("../photos", dir + "/out/depth");
  EXPECT_THROW(CheckNotAnInput(dir + "/out/depth/000.png", {dir + "/photos/000.png"}, "output"),
               Error);
  EXPECT_NO_THROW(CheckNotAnInput(dir + "/out/depth/001.png", {dir + "/photos/000.png"}, "output"));
  EXPECT_NO_THROW(CheckNotAnInput(dir + "/out/new/000.png", {dir + "/photos/000.png"}, "output"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace test3r
