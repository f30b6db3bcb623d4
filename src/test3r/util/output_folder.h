#pragma once

// One run's outputs, published together. A reconstruction writes a dozen files; a kill or an
// error half-way must not leave a mix of this run's and an earlier run's files that looks
// complete, and a rerun must not leave files the new run did not write (depth/002.npy of three
// images beside a two-image result).

#include <string>
#include <vector>

namespace test3r {

// What a finished run leaves in its folder: the files it wrote, one relative path per entry.
inline constexpr const char* kOutputRecord = ".test3r-outputs.json";

// Before any work: an Error naming `dir` when it holds an earlier run's outputs (its record, or
// one of `names`, the top-level entries this run writes) and `overwrite` is false. Creates
// nothing.
void CheckOutputFolder(const std::string& dir, const std::vector<std::string>& names,
                       bool overwrite);

// Files go to staging() (a hidden folder inside `dir`, named with the process id); Commit() moves
// them into `dir`, removes the files the earlier run recorded and this one did not write, and
// writes the new record last. Without Commit() (an exception), the destructor removes the staging
// folder and `dir` keeps the earlier run's files untouched; after a SIGKILL only the staging
// folder is left, named as unfinished, and the next run into `dir` removes it.
class OutputFolder {
 public:
  OutputFolder(const std::string& dir, const std::vector<std::string>& names, bool overwrite);
  ~OutputFolder();
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;

  const std::string& staging() const { return staging_; }
  // `files`: relative paths under staging(), as written.
  void Commit(const std::vector<std::string>& files);

 private:
  std::string dir_, staging_;
  bool committed_ = false;
};

// The files an earlier run recorded in `dir` (empty without a record). Entries that are not plain
// relative paths inside `dir` are ignored, so a forged record cannot name files elsewhere.
std::vector<std::string> RecordedOutputs(const std::string& dir);

}  // namespace test3r
