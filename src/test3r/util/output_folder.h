#pragma once

// One run's outputs, published together. A reconstruction writes a dozen files; a kill or an
// error half-way must not leave a mix of this run's and an earlier run's files that looks
// complete, and a rerun must not leave files the new run did not write (depth/002.npy of three
// images beside a two-image result). Nothing a run publishes, replaces or removes lies outside the
// folder or is one of the run's inputs.

#include <string>
#include <vector>

namespace test3r {

// What a finished run leaves in its folder: the files it wrote, one relative path per entry.
inline constexpr const char* kOutputRecord = ".test3r-outputs.json";
// Present only while a commit is under way (or was interrupted): the staging folder, the files to
// move in and the earlier run's entries to remove. The next run finishes what it lists.
inline constexpr const char* kCommitJournal = ".test3r-commit.json";

// Before any work: an Error naming `dir` when it holds an earlier run's outputs (its record, an
// unfinished commit, or one of `names`, the top-level entries this run writes) and `overwrite` is
// false. Also an Error when the run would replace or remove one of `inputs` (the files it reads,
// compared by real path: an earlier run's recorded file or an entry of `names`), when one of
// `names` in `dir` is a symbolic link, or when a name holds a control character. Creates nothing.
void CheckOutputFolder(const std::string& dir, const std::vector<std::string>& names,
                       bool overwrite, const std::vector<std::string>& inputs = {});

// Files go to staging() (a hidden folder inside `dir`, named with the process id); Commit() moves
// them into `dir`, removes the files the earlier run recorded and this one did not write, and
// writes the new record. The constructor first runs CheckOutputFolder, then finishes a commit that
// a killed run left unfinished (kCommitJournal), then removes the staging folders of killed runs
// and the record or journal that a kill cut short while it was being written.
//
// Without Commit() (an exception during the work), the destructor removes the staging folder and
// `dir` keeps the earlier run's files untouched. Commit() checks everything it can before it
// changes anything (an Error then leaves `dir` as it was), writes kCommitJournal, and only then
// moves and removes files; from that point an interruption (a kill, or an error) is finished by
// the next OutputFolder or RecordedOutputs on `dir`, which gives the new run's complete set.
class OutputFolder {
 public:
  // `inputs`: the files the run reads; none of them is ever replaced or removed.
  OutputFolder(const std::string& dir, const std::vector<std::string>& names, bool overwrite,
               const std::vector<std::string>& inputs = {});
  ~OutputFolder();
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;

  const std::string& staging() const { return staging_; }
  // `files`: relative paths of regular files under staging(), as written. Error (before anything
  // changes) for a path that is not plain and relative, holds a control character, is listed
  // twice or is missing, for a target that is an input, a folder, or lies in or behind a symbolic
  // link inside `dir`.
  void Commit(const std::vector<std::string>& files);

 private:
  std::string dir_, real_dir_, staging_;  // as given, canonical, and the staging folder
  std::vector<std::string> inputs_;
  bool commit_started_ = false;
  bool journal_written_ = false;  // from here on the staging folder belongs to the journal
};

// The files an earlier run recorded in `dir` (empty without a record), after finishing a commit
// that a run which is gone left unfinished. Entries that are not plain relative paths, hold
// control characters or lead outside `dir` or through a symbolic link in it are ignored, as is a
// record that is not a JSON object with a "files" array; duplicates are listed once.
std::vector<std::string> RecordedOutputs(const std::string& dir);

// For tests only: called with 0, 1, 2, ... before each step of Commit() that changes the folder
// (writing the journal, removing the old record, each move, each removal, writing the record,
// removing the staging folder, removing the journal). A test makes it throw, or _exit in a forked
// child, at step k to check that the next run finishes the commit. nullptr (the default): none.
using CommitStepHookForTests = void (*)(int step);
void SetCommitStepHookForTests(CommitStepHookForTests hook);

}  // namespace test3r
