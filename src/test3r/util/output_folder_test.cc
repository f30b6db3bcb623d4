#include "test3r/util/output_folder.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <stdexcept>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r {
namespace {

const std::vector<std::string> kNames = {"a.txt", "maps"};

std::string CheckMessage(const std::string& dir, const std::vector<std::string>& names) {
  try {
    CheckOutputFolder(dir, names, false);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// One run writing `files` (each holding `text`) through an OutputFolder.
void WriteRun(const std::string& dir, const std::vector<std::string>& files,
              const std::string& text, bool overwrite) {
  OutputFolder folder(dir, kNames, overwrite);
  for (const std::string& f : files) {
    fs::create_directories((fs::path(folder.staging()) / f).parent_path());
    WriteFileAtomic((fs::path(folder.staging()) / f).string(), text);
  }
  folder.Commit(files);
}

bool HasStaging(const std::string& dir) {
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().rfind(".test3r-unfinished-", 0) == 0) return true;
  return false;
}

TEST(OutputFolder, PublishesTheFilesAndTheirRecord) {
  const std::string dir = testing::MakeTempDir("t3out") + "/run";
  WriteRun(dir, {"a.txt", "maps/0.npy", "maps/1.npy"}, "one", false);
  EXPECT_EQ(ReadFile(dir + "/maps/1.npy"), "one");
  EXPECT_EQ(RecordedOutputs(dir), (std::vector<std::string>{"a.txt", "maps/0.npy", "maps/1.npy"}));
  EXPECT_FALSE(HasStaging(dir));
  fs::remove_all(fs::path(dir).parent_path());
}

TEST(OutputFolder, AnEarlierRunIsRefusedThenReplacedWithOverwrite) {
  const std::string dir = testing::MakeTempDir("t3out");
  WriteRun(dir, {"a.txt", "maps/0.npy", "maps/1.npy", "maps/2.npy"}, "three", false);
  WriteFileAtomic(dir + "/user.txt", "mine");
  const std::string message = CheckMessage(dir, kNames);
  EXPECT_NE(message.find(dir), std::string::npos) << message;
  EXPECT_NE(message.find("--overwrite"), std::string::npos) << message;
  EXPECT_THROW(WriteRun(dir, {"a.txt"}, "x", false), Error);
  EXPECT_EQ(ReadFile(dir + "/a.txt"), "three");

  WriteRun(dir, {"a.txt", "maps/0.npy", "maps/1.npy"}, "two", true);
  EXPECT_EQ(ReadFile(dir + "/maps/0.npy"), "two");
  EXPECT_FALSE(fs::exists(dir + "/maps/2.npy"));   // recorded by the earlier run, not rewritten
  EXPECT_EQ(ReadFile(dir + "/user.txt"), "mine");  // never recorded: kept
  WriteRun(dir, {"a.txt"}, "one", true);
  EXPECT_FALSE(fs::exists(dir + "/maps"));  // emptied folders go too
  fs::remove_all(dir);
}

TEST(OutputFolder, OutputsOfAnotherToolAreRefusedByName) {
  const std::string dir = testing::MakeTempDir("t3out");
  fs::create_directories(dir + "/maps");
  EXPECT_NE(CheckMessage(dir, kNames).find("maps"), std::string::npos);
  EXPECT_NO_THROW(CheckOutputFolder(dir, {"b.txt"}, false));
  fs::remove_all(dir);
}

TEST(OutputFolder, AFailedRunLeavesTheEarlierOneAsItWas) {
  const std::string dir = testing::MakeTempDir("t3out");
  WriteRun(dir, {"a.txt", "maps/0.npy"}, "old", false);
  try {
    OutputFolder folder(dir, kNames, true);
    WriteFileAtomic(folder.staging() + "/a.txt", "new");
    throw std::runtime_error("the work failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(ReadFile(dir + "/a.txt"), "old");
  EXPECT_EQ(RecordedOutputs(dir).size(), 2u);
  EXPECT_FALSE(HasStaging(dir));
  fs::remove_all(dir);
}

TEST(OutputFolder, AKilledRunsStagingIsRemovedByTheNextRun) {
  const std::string dir = testing::MakeTempDir("t3out");
  // No process has this pid (above the kernel's pid_max).
  const std::string abandoned = dir + "/.test3r-unfinished-99999999";
  fs::create_directories(abandoned);
  WriteFileAtomic(abandoned + "/a.txt", "half");
  WriteRun(dir, {"a.txt"}, "whole", false);
  EXPECT_FALSE(fs::exists(abandoned));
  EXPECT_EQ(ReadFile(dir + "/a.txt"), "whole");
  fs::remove_all(dir);
}

TEST(OutputFolder, AForgedRecordNamesNothingOutsideTheFolder) {
  const std::string root = testing::MakeTempDir("t3out");
  const std::string dir = root + "/run";
  fs::create_directories(dir);
  WriteFileAtomic(root + "/precious.txt", "keep");
  WriteFileAtomic(dir + "/" + kOutputRecord, R"({"files": ["../precious.txt", ")" + root +
                                                 R"(/precious.txt", "./a", "ok.txt"]})");
  EXPECT_EQ(RecordedOutputs(dir), std::vector<std::string>{"ok.txt"});
  WriteRun(dir, {"a.txt"}, "x", true);
  EXPECT_EQ(ReadFile(root + "/precious.txt"), "keep");
  fs::remove_all(root);
}

}  // namespace
}  // namespace test3r
