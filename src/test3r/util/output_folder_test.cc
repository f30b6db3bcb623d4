#include "test3r/util/output_folder.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <functional>
#include <set>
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
              const std::string& text, bool overwrite,
              const std::vector<std::string>& inputs = {}) {
  OutputFolder folder(dir, kNames, overwrite, inputs);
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

// Every entry under `dir`, links not followed; folders end with "/".
std::set<std::string> Tree(const std::string& dir) {
  std::set<std::string> entries;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string rel = e.path().lexically_relative(dir).string();
    entries.insert(e.is_directory() && !e.is_symlink() ? rel + "/" : rel);
  }
  return entries;
}

std::string ErrorOf(const std::function<void()>& run) {
  try {
    run();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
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
  // A record cut short while WriteFileAtomic wrote it, and a user's file of a similar name.
  const std::string half_record = dir + "/" + kOutputRecord + ".tmp99999999_123";
  const std::string users = dir + "/" + kOutputRecord + ".tmpnotes";
  WriteFileAtomic(half_record, "{\"fi");
  WriteFileAtomic(users, "mine");
  WriteRun(dir, {"a.txt"}, "whole", true);
  EXPECT_FALSE(fs::exists(abandoned));
  EXPECT_FALSE(fs::exists(half_record));
  EXPECT_EQ(ReadFile(users), "mine");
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

TEST(OutputFolder, AForgedRecordCannotReachOutThroughASymlinkedFolder) {
  const std::string root = testing::MakeTempDir("t3out");
  const std::string dir = root + "/run";
  fs::create_directories(root + "/victims/dir");
  fs::create_directories(dir + "/userdir");
  WriteFileAtomic(root + "/victims/v.txt", "keep");
  WriteFileAtomic(root + "/victims/dir/w.txt", "keep too");
  fs::create_directory_symlink("../victims", dir + "/linkdir");              // depth 1, relative
  fs::create_directory_symlink(root + "/victims/dir", dir + "/userdir/ld");  // depth 2, absolute
  fs::create_symlink("../victims/v.txt", dir + "/top.txt");                  // the file itself
  WriteFileAtomic(dir + "/" + kOutputRecord,
                  R"({"files": ["linkdir/v.txt", "userdir/ld/w.txt", "top.txt", "ok.txt"]})");
  EXPECT_EQ(RecordedOutputs(dir), std::vector<std::string>{"ok.txt"});
  WriteRun(dir, {"a.txt"}, "x", true);
  EXPECT_EQ(ReadFile(root + "/victims/v.txt"), "keep");
  EXPECT_EQ(ReadFile(root + "/victims/dir/w.txt"), "keep too");
  EXPECT_TRUE(fs::is_symlink(dir + "/userdir/ld"));  // the emptied-folder sweep keeps links
  EXPECT_TRUE(fs::is_symlink(dir + "/linkdir"));
  EXPECT_TRUE(fs::is_symlink(dir + "/top.txt"));
  fs::remove_all(root);
}

TEST(OutputFolder, RecordEntriesWithControlCharactersAreIgnored) {
  const std::string dir = testing::MakeTempDir("t3out");
  WriteFileAtomic(dir + "/notes.txt", "mine");
  WriteFileAtomic(dir + "/bell\a.txt", "mine too");
  WriteFileAtomic(dir + "/tab\t.txt", "and mine");
  // "\u0000" decodes to an embedded NUL, which a system call reads as the end of the name.
  WriteFileAtomic(dir + "/" + kOutputRecord,
                  R"({"files": ["notes.txt\u0000x", "bell\u0007.txt", "tab\t.txt"]})");
  EXPECT_EQ(RecordedOutputs(dir), std::vector<std::string>{});
  WriteRun(dir, {"a.txt"}, "x", true);
  EXPECT_EQ(ReadFile(dir + "/notes.txt"), "mine");
  EXPECT_EQ(ReadFile(dir + "/bell\a.txt"), "mine too");
  EXPECT_EQ(ReadFile(dir + "/tab\t.txt"), "and mine");
  fs::remove_all(dir);
}

TEST(OutputFolder, ARunsOwnNamesWithControlCharactersAreErrors) {
  const std::string dir = testing::MakeTempDir("t3out");
  const std::string with_nul("notes.txt\0x", 11);
  WriteFileAtomic(dir + "/notes.txt", "mine");
  {
    OutputFolder folder(dir, kNames, true);
    WriteFileAtomic(folder.staging() + "/notes.txt", "overwritten");
    const std::string message = ErrorOf([&] { folder.Commit({with_nul}); });
    EXPECT_NE(message.find("notes.txt\\x00x"), std::string::npos) << message;
  }
  {
    OutputFolder folder(dir, kNames, true);
    const std::string message = ErrorOf([&] { folder.Commit({"a\nb.txt"}); });
    EXPECT_NE(message.find("a\\x0ab.txt"), std::string::npos) << message;
  }
  const std::string message = ErrorOf([&] { OutputFolder folder(dir, {"maps\x1b"}, true); });
  EXPECT_NE(message.find("maps\\x1b"), std::string::npos) << message;
  EXPECT_EQ(ReadFile(dir + "/notes.txt"), "mine");
  EXPECT_EQ(Tree(dir), (std::set<std::string>{"notes.txt"}));
  fs::remove_all(dir);
}

TEST(OutputFolder, DamagedRecordsAndDuplicatesRemoveNothingUnexpected) {
  const std::string dir = testing::MakeTempDir("t3out");
  WriteFileAtomic(dir + "/notes.txt", "mine");
  for (const std::string record :
       {"", "  \n\t ", R"({"files": "notes.txt"})", R"({"files": {"a": "notes.txt"}})",
        R"(["notes.txt"])", R"({"other": ["notes.txt"]})"}) {
    WriteFileAtomic(dir + "/" + kOutputRecord, record);
    EXPECT_EQ(RecordedOutputs(dir), std::vector<std::string>{}) << record;
    EXPECT_NO_THROW(WriteRun(dir, {"a.txt"}, "x", true)) << record;
    EXPECT_EQ(ReadFile(dir + "/notes.txt"), "mine") << record;
  }
  // Entries that are not strings are skipped, the others kept; a duplicate is listed once.
  WriteFileAtomic(dir + "/old.txt", "old");
  WriteFileAtomic(
      dir + "/" + kOutputRecord,
      R"({"files": [1, null, ["notes.txt"], {"f": "notes.txt"}, "old.txt", "old.txt"]})");
  EXPECT_EQ(RecordedOutputs(dir), std::vector<std::string>{"old.txt"});
  EXPECT_NO_THROW(WriteRun(dir, {"a.txt"}, "x", true));
  EXPECT_EQ(Tree(dir), (std::set<std::string>{kOutputRecord, "a.txt", "notes.txt"}));
  // A run listing a file twice is a caller's mistake, told before anything changes.
  OutputFolder folder(dir, kNames, true);
  WriteFileAtomic(folder.staging() + "/a.txt", "y");
  EXPECT_NE(ErrorOf([&] {
              folder.Commit({"a.txt", "a.txt"});
            }).find("listed twice"),
            std::string::npos);
  EXPECT_EQ(ReadFile(dir + "/a.txt"), "x");
  fs::remove_all(dir);
}

TEST(OutputFolder, AnInputInsideTheFolderIsNeverReplacedOrRemoved) {
  const std::string dir = testing::MakeTempDir("t3out");
  // An earlier run's recorded file given as an input: a rerun replaces or removes every one.
  WriteRun(dir, {"a.txt", "depth/000.png", "maps/2.npy"}, "photo", false);
  for (const std::string& input : {dir + "/depth/000.png", dir + "/maps/2.npy"}) {
    const std::string message = ErrorOf([&] {
      CheckOutputFolder(dir, kNames, true, {dir + "/x.png", input});
    });
    EXPECT_NE(message.find("is an input"), std::string::npos) << message;
    EXPECT_NE(ErrorOf([&] { WriteRun(dir, {"depth/000.png"}, "new", true, {input}); }), "");
  }
  EXPECT_EQ(ReadFile(dir + "/depth/000.png"), "photo");
  EXPECT_EQ(ReadFile(dir + "/maps/2.npy"), "photo");
  fs::remove_all(dir);
  fs::create_directories(dir + "/depth");

  // No record: the constructor cannot know that depth/000.png will be written; Commit refuses
  // before it moves anything.
  WriteFileAtomic(dir + "/depth/000.png", "photo");
  WriteFileAtomic(dir + "/depth/001.png", "other photo");
  const std::vector<std::string> photos = {dir + "/depth/000.png", dir + "/depth/001.png"};
  {
    OutputFolder folder(dir, {"a.txt", "depth"}, true, photos);
    fs::create_directories(folder.staging() + "/depth");
    for (const std::string f : {"a.txt", "depth/000.png"})
      WriteFileAtomic(folder.staging() + "/" + f, "output");
    const std::string message = ErrorOf([&] { folder.Commit({"a.txt", "depth/000.png"}); });
    EXPECT_NE(message.find("depth/000.png: is an input"), std::string::npos) << message;
  }
  EXPECT_EQ(Tree(dir), (std::set<std::string>{"depth/", "depth/000.png", "depth/001.png"}));
  EXPECT_EQ(ReadFile(dir + "/depth/000.png"), "photo");

  // An input at a top-level name (a JPEG called preview.ply), however it is spelled.
  WriteFileAtomic(dir + "/preview.ply", "jpeg");
  const std::string message = ErrorOf(
      [&] { OutputFolder folder(dir, {"preview.ply"}, true, {dir + "/depth/../preview.ply"}); });
  EXPECT_NE(message.find("is an input"), std::string::npos) << message;
  EXPECT_EQ(ReadFile(dir + "/preview.ply"), "jpeg");
  fs::remove_all(dir);
}

TEST(OutputFolder, NothingIsWrittenThroughASymlinkedFolder) {
  const std::string root = testing::MakeTempDir("t3out");
  const std::string dir = root + "/run";
  fs::create_directories(root + "/elsewhere");
  fs::create_directories(dir + "/maps");
  WriteFileAtomic(root + "/elsewhere/000.png", "theirs");
  fs::create_directory_symlink(root + "/elsewhere", dir + "/depth");
  fs::create_directory_symlink(root + "/elsewhere", dir + "/maps/sub");
  // A top-level name that is a link is refused up front.
  const std::string message = ErrorOf([&] { OutputFolder folder(dir, {"depth"}, true); });
  EXPECT_NE(message.find("symbolic link"), std::string::npos) << message;
  // Deeper, or under a name the caller did not declare: Commit refuses before moving anything.
  for (const std::string file : {"depth/000.png", "maps/sub/000.png"}) {
    OutputFolder folder(dir, kNames, true);
    fs::create_directories((fs::path(folder.staging()) / file).parent_path());
    WriteFileAtomic(folder.staging() + "/a.txt", "ours");
    WriteFileAtomic(folder.staging() + "/" + file, "ours");
    const std::string why = ErrorOf([&] { folder.Commit({"a.txt", file}); });
    EXPECT_NE(why.find("passes through the symbolic link"), std::string::npos) << why;
  }
  EXPECT_EQ(ReadFile(root + "/elsewhere/000.png"), "theirs");
  EXPECT_EQ(Tree(dir), (std::set<std::string>{"depth", "maps/", "maps/sub"}));
  fs::remove_all(root);
}

// The commit that the kill tests cut short: an earlier run's files ("old") replaced by a new set
// ("new") in which maps/2.npy and extra/only_old.txt are stale.
const std::vector<std::string> kOldFiles = {"a.txt", "maps/0.npy", "maps/1.npy", "maps/2.npy",
                                            "extra/only_old.txt"};
const std::vector<std::string> kNewFiles = {"a.txt", "b.txt", "maps/0.npy", "maps/1.npy"};
const std::set<std::string> kNewTree = {kOutputRecord, "a.txt",      "b.txt",    "maps/",
                                        "maps/0.npy",  "maps/1.npy", "notes.txt"};
const std::set<std::string> kOldTree = {kOutputRecord,        "a.txt",      "extra/",
                                        "extra/only_old.txt", "maps/",      "maps/0.npy",
                                        "maps/1.npy",         "maps/2.npy", "notes.txt"};

std::string OldRunFolder() {
  const std::string dir = testing::MakeTempDir("t3kill");
  WriteRun(dir, kOldFiles, "old", false);
  WriteFileAtomic(dir + "/notes.txt", "mine");
  return dir;
}

// Exactly one complete set: the new run's (or, for a commit cut before its journal, the old one).
void ExpectOneCompleteSet(const std::string& dir, bool new_set, const std::string& context) {
  EXPECT_EQ(Tree(dir), new_set ? kNewTree : kOldTree) << context;
  for (const std::string& f : new_set ? kNewFiles : kOldFiles)
    EXPECT_EQ(ReadFile(dir + "/" + f), new_set ? "new" : "old") << context << " " << f;
  EXPECT_EQ(RecordedOutputs(dir), new_set ? kNewFiles : kOldFiles) << context;
  EXPECT_EQ(ReadFile(dir + "/notes.txt"), "mine") << context;
}

constexpr int kKilledExit = 77;
int kill_at_step = -1;
void ExitAtTheKillStep(int step) {
  if (step == kill_at_step) ::_exit(kKilledExit);  // no unwinding, no destructors: like SIGKILL
}
struct Interrupted {};
void ThrowAtTheKillStep(int step) {
  if (step == kill_at_step) throw Interrupted{};
}

// The new run in a child process that dies at `step`; its exit code (0: the commit has fewer
// steps and finished).
int RunKilledAt(const std::string& dir, int step) {
  const pid_t child = ::fork();
  if (child == 0) {
    kill_at_step = step;
    SetCommitStepHookForTests(ExitAtTheKillStep);
    try {
      WriteRun(dir, kNewFiles, "new", true);
    } catch (...) {
      ::_exit(3);
    }
    ::_exit(0);
  }
  int status = 0;
  if (child < 0 || ::waitpid(child, &status, 0) != child) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(OutputFolder, AKillAtEveryStepOfCommitIsFinishedByTheNextRun) {
  int steps = 0;
  for (; steps < 100; ++steps) {
    bool finished = false;
    // The next run's OutputFolder and a reader of the record both finish the commit.
    for (const bool by_next_run : {true, false}) {
      const std::string dir = OldRunFolder();
      const int code = RunKilledAt(dir, steps);
      const std::string context = "killed at step " + std::to_string(steps) +
                                  (by_next_run ? ", then a new OutputFolder" : ", then a reader");
      ASSERT_TRUE(code == kKilledExit || code == 0) << context << ": exit " << code;
      finished = code == 0;
      // Step 0 comes before the journal: the old set is still whole, beside the dead staging.
      const bool before_journal = steps == 0;
      if (by_next_run) {
        OutputFolder next(dir, kNames, true);
      } else {
        EXPECT_EQ(RecordedOutputs(dir), before_journal ? kOldFiles : kNewFiles) << context;
        // A reader leaves a dead run's staging folder without a journal to the next run.
        if (before_journal) OutputFolder next(dir, kNames, true);
      }
      ExpectOneCompleteSet(dir, !before_journal, context);
      fs::remove_all(dir);
    }
    if (finished) break;
  }
  // Journal, old record, 4 moves, 2 removals, record, staging folder, journal.
  EXPECT_EQ(steps, 11);
}

TEST(OutputFolder, AnErrorAtEveryStepOfCommitIsFinishedByTheNextRun) {
  for (kill_at_step = 0; kill_at_step < 11; ++kill_at_step) {
    const std::string dir = OldRunFolder();
    SetCommitStepHookForTests(ThrowAtTheKillStep);
    EXPECT_THROW(WriteRun(dir, kNewFiles, "new", true), Interrupted);
    SetCommitStepHookForTests(nullptr);
    // The destructor ran, but it leaves the staging folder to the journal.
    { OutputFolder next(dir, kNames, true); }
    ExpectOneCompleteSet(dir, kill_at_step > 0, "error at step " + std::to_string(kill_at_step));
    fs::remove_all(dir);
  }
  kill_at_step = -1;
}

TEST(OutputFolder, AForgedJournalMovesAndRemovesNothingOutside) {
  const std::string root = testing::MakeTempDir("t3out");
  const std::string dir = root + "/run";
  fs::create_directories(root + "/victims");
  fs::create_directories(dir);
  WriteFileAtomic(root + "/victims/v.txt", "keep");
  fs::create_directory_symlink("../victims", dir + "/linkdir");
  // A staging folder that is a link to elsewhere: its files are not moved in.
  fs::create_directory_symlink("../victims", dir + "/.test3r-unfinished-99999999");
  WriteFileAtomic(dir + "/" + kCommitJournal,
                  R"({"staging": ".test3r-unfinished-99999999", "files": ["v.txt", "../x"],
                      "remove": ["linkdir/v.txt", "../victims/v.txt"]})");
  WriteRun(dir, {"a.txt"}, "x", true);
  EXPECT_EQ(ReadFile(root + "/victims/v.txt"), "keep");
  EXPECT_FALSE(fs::exists(dir + "/v.txt"));
  // A staging name that is not one is a damaged journal: removed, nothing else done.
  WriteFileAtomic(dir + "/" + kCommitJournal,
                  R"({"staging": "../victims", "files": ["v.txt"], "remove": []})");
  WriteRun(dir, {"a.txt"}, "y", true);
  EXPECT_EQ(ReadFile(root + "/victims/v.txt"), "keep");
  EXPECT_FALSE(fs::exists(dir + "/" + kCommitJournal));
  fs::remove_all(root);
}

TEST(OutputFolder, ACommitOfALiveProcessIsLeftToIt) {
  const std::string dir = testing::MakeTempDir("t3out");
  WriteRun(dir, {"a.txt"}, "x", false);
  // The parent process (the test runner's) is alive; a journal naming it is not ours to finish.
  const std::string staging = ".test3r-unfinished-" + std::to_string(::getppid());
  fs::create_directories(dir + "/" + staging);
  WriteFileAtomic(dir + "/" + staging + "/a.txt", "theirs");
  WriteFileAtomic(dir + "/" + kCommitJournal,
                  R"({"staging": ")" + staging + R"(", "files": ["a.txt"], "remove": []})");
  const std::string message = ErrorOf([&] { OutputFolder folder(dir, kNames, true); });
  EXPECT_NE(message.find("another run"), std::string::npos) << message;
  EXPECT_EQ(ReadFile(dir + "/a.txt"), "x");
  EXPECT_TRUE(fs::exists(dir + "/" + staging + "/a.txt"));
  EXPECT_TRUE(fs::exists(dir + "/" + kCommitJournal));
  // Without --overwrite an unfinished commit counts as an earlier run.
  EXPECT_NE(CheckMessage(dir, {"b.txt"}).find(kCommitJournal), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace test3r
