#include "test3r/util/output_folder.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <iterator>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <system_error>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/overwrite_guard.h"

namespace fs = std::filesystem;

namespace test3r {
namespace {

constexpr const char* kStagingPrefix = ".test3r-unfinished-";

CommitStepHookForTests commit_step_hook = nullptr;

bool HasControlCharacter(const std::string& text) {
  return std::any_of(text.begin(), text.end(),
                     [](unsigned char c) { return c < 0x20 || c == 0x7f; });
}

// The name as one line of an error message can show it: control characters as \xNN.
std::string Printable(const std::string& text) {
  std::string shown;
  for (const unsigned char c : text) {
    if (c < 0x20 || c == 0x7f) {
      char escaped[8];
      std::snprintf(escaped, sizeof(escaped), "\\x%02x", c);
      shown += escaped;
    } else {
      shown += static_cast<char>(c);
    }
  }
  return shown;
}

// A relative path of plain names. Control characters are refused because an embedded NUL cuts
// the name short at the system call ("notes.txt\0x" would name the user's notes.txt).
bool IsSafeEntry(const std::string& path) {
  if (path.empty() || HasControlCharacter(path)) return false;
  const fs::path p(path);
  if (p.is_absolute() || p.has_root_name() || p.has_root_directory()) return false;
  for (const fs::path& part : p)
    if (part == ".." || part == "." || part.empty()) return false;
  return true;
}

// Why `root / entry` must not be written, replaced or removed, or "" when it may be: the entry is
// plain, every existing part of it below `root` (a canonical folder) is a real folder (the last
// may be a file) and none is a symbolic link, and its resolved path lies inside `root`. The text
// of the path alone is not enough: OUT/linkdir -> ../victims makes "linkdir/v.txt" a file
// elsewhere.
std::string UnsafeReason(const fs::path& root, const std::string& entry) {
  if (!IsSafeEntry(entry)) return "is not a plain relative path of printable characters";
  const fs::path relative(entry);
  fs::path at = root;
  for (auto part = relative.begin(); part != relative.end(); ++part) {
    at /= *part;
    std::error_code ec;
    const fs::file_status status = fs::symlink_status(at, ec);
    if (status.type() == fs::file_type::not_found) break;  // the rest does not exist either
    if (ec) return "cannot be checked (" + at.string() + ": " + ec.message() + ")";
    const bool last = std::next(part) == relative.end();
    if (fs::is_symlink(status))
      return (last ? "is the symbolic link " : "passes through the symbolic link ") + at.string();
    if (!last && !fs::is_directory(status))
      return "passes through " + at.string() + ", which is not a folder";
  }
  std::error_code ec;
  const fs::path resolved = fs::weakly_canonical(root / relative, ec);
  if (ec) return "cannot be resolved: " + ec.message();
  const fs::path inside = resolved.lexically_relative(root);
  if (inside.empty() || inside == "." || *inside.begin() == "..")
    return "resolves to " + resolved.string() + ", outside " + root.string();
  return "";
}

bool IsRegularFile(const fs::path& path) {
  std::error_code ec;
  return fs::is_regular_file(fs::symlink_status(path, ec));
}

bool IsRealFolder(const fs::path& path) {
  std::error_code ec;
  return fs::is_directory(fs::symlink_status(path, ec));
}

bool Exists(const fs::path& path) {
  std::error_code ec;
  return fs::exists(fs::symlink_status(path, ec));
}

// The process id in a staging folder's name; 0 for a name that is not a staging folder's.
pid_t StagingOwner(const std::string& name) {
  if (name.rfind(kStagingPrefix, 0) != 0) return 0;
  const std::string pid_text = name.substr(std::char_traits<char>::length(kStagingPrefix));
  // A pid has at most 7 digits (pid_max <= 2^22); longer names are not ours and would overflow.
  if (pid_text.empty() || pid_text.size() > 9 ||
      !std::all_of(pid_text.begin(), pid_text.end(),
                   [](unsigned char c) { return std::isdigit(c); }))
    return 0;
  return static_cast<pid_t>(std::stol(pid_text));
}

bool ProcessIsGone(pid_t pid) { return ::kill(pid, 0) != 0 && errno == ESRCH; }

std::string StagingName() { return kStagingPrefix + std::to_string(::getpid()); }

// The valid entries of `list` (a JSON array), each once, in order; anything else is ignored.
std::vector<std::string> SafeEntries(const nlohmann::json& list) {
  std::vector<std::string> entries;
  if (!list.is_array()) return entries;
  std::set<std::string> seen;
  for (const auto& item : list) {
    if (!item.is_string()) continue;
    const std::string entry = item.get<std::string>();
    if (IsSafeEntry(entry) && seen.insert(entry).second) entries.push_back(entry);
  }
  return entries;
}

// A JSON object read from `path`, or nullopt when it is missing, not a file or not an object.
std::optional<nlohmann::json> ReadJsonObject(const fs::path& path) {
  if (!IsRegularFile(path)) return std::nullopt;
  try {
    nlohmann::json j = nlohmann::json::parse(ReadFile(path.string()));
    if (j.is_object()) return j;
  } catch (const nlohmann::json::exception&) {
  } catch (const Error&) {
  }
  return std::nullopt;
}

// The record as it is, without finishing an interrupted commit.
std::vector<std::string> ReadRecord(const fs::path& dir) {
  const std::optional<nlohmann::json> j = ReadJsonObject(dir / kOutputRecord);
  if (!j || !j->contains("files")) return {};  // a damaged record removes nothing
  return SafeEntries((*j)["files"]);
}

void WriteRecord(const fs::path& dir, const std::vector<std::string>& files) {
  WriteFileAtomic((dir / kOutputRecord).string(), nlohmann::json{{"files", files}}.dump(1) + "\n");
}

// What a commit is about to do, written before it changes anything.
struct Journal {
  std::string staging;                // the staging folder's name inside the output folder
  std::vector<std::string> files;     // to move from the staging folder into the output folder
  std::vector<std::string> removals;  // the earlier run's entries that this run does not write
};

// nullopt without a journal or for one that is damaged (then it lists nothing to trust).
std::optional<Journal> ReadJournal(const fs::path& dir) {
  const std::optional<nlohmann::json> j = ReadJsonObject(dir / kCommitJournal);
  if (!j || !j->contains("staging") || !(*j)["staging"].is_string() || !j->contains("files") ||
      !j->contains("remove"))
    return std::nullopt;
  Journal journal{(*j)["staging"].get<std::string>(), SafeEntries((*j)["files"]),
                  SafeEntries((*j)["remove"])};
  if (StagingOwner(journal.staging) <= 0) return std::nullopt;
  // An entry listed in both would be removed right after it was moved in.
  const std::set<std::string> moved(journal.files.begin(), journal.files.end());
  journal.removals.erase(std::remove_if(journal.removals.begin(), journal.removals.end(),
                                        [&](const std::string& e) { return moved.count(e) > 0; }),
                         journal.removals.end());
  return journal;
}

void WriteJournal(const fs::path& dir, const Journal& journal) {
  const nlohmann::json j = {
      {"staging", journal.staging}, {"files", journal.files}, {"remove", journal.removals}};
  std::string text;
  try {
    text = j.dump(1) + "\n";
  } catch (const nlohmann::json::exception&) {
    Fail("output names in ", dir.string(), " are not valid UTF-8; nothing was published");
  }
  WriteFileAtomic((dir / kCommitJournal).string(), text);
}

// Calls the test hook before a step of Commit that changes the folder; `step` is nullptr when an
// interrupted commit is being finished (no hook then).
void BeforeStep(int* step) {
  if (step == nullptr) return;
  if (commit_step_hook != nullptr) commit_step_hook(*step);
  ++*step;
}

// Removes `entry` (a regular file, never a link) and the folders above it that it leaves empty,
// up to `root`. An unsafe path is left alone: a forged record may name anything.
void RemoveStaleEntry(const fs::path& root, const std::string& entry) {
  if (!UnsafeReason(root, entry).empty()) return;
  std::error_code ec;
  const fs::path stale = root / entry;
  if (IsRegularFile(stale)) fs::remove(stale, ec);
  for (fs::path parent = stale.parent_path(); parent != root; parent = parent.parent_path()) {
    if (!IsRealFolder(parent) || !fs::is_empty(parent, ec) || ec) break;
    fs::remove(parent, ec);
  }
}

// Error naming `dir`'s entry when it is one of `inputs`: every file an earlier run recorded is
// either replaced or removed by the next commit.
void CheckEntriesAreNotInputs(const std::string& dir, const fs::path& root,
                              const std::vector<std::string>& entries,
                              const std::vector<std::string>& inputs, const char* what) {
  if (inputs.empty()) return;
  for (const std::string& entry : entries)
    if (UnsafeReason(root, entry).empty())
      CheckNotAnInput((fs::path(dir) / entry).string(), inputs, what);
}

// Carries out `journal` (already written): moves what is still in its staging folder, removes the
// earlier run's entries, writes the record of what was published, removes the staging folder and
// the journal last. Commit uses it, and so does the next run after an interruption: moving a file
// or removing one is never done twice, so every step can be redone from the journal.
void ApplyJournal(const fs::path& root, const Journal& journal, int* step) {
  const fs::path staging = root / journal.staging;
  const bool staging_is_ours = IsRealFolder(staging);
  std::error_code ec;
  // The earlier record goes first: a reader without the journal then sees no complete set.
  BeforeStep(step);
  fs::remove(root / kOutputRecord, ec);
  std::vector<std::string> published;
  for (const std::string& file : journal.files) {
    const fs::path source = staging / file, target = root / file;
    if (!UnsafeReason(root, file).empty()) continue;  // forged, or changed since the check
    if (staging_is_ours && UnsafeReason(staging, file).empty() && IsRegularFile(source)) {
      BeforeStep(step);
      fs::create_directories(target.parent_path(), ec);
      if (ec) Fail("cannot create directory ", target.parent_path().string(), ": ", ec.message());
      fs::rename(source, target, ec);
      if (ec) Fail("cannot move ", file, " into ", root.string(), ": ", ec.message());
    }
    if (IsRegularFile(target)) published.push_back(file);
  }
  for (const std::string& entry : journal.removals) {
    BeforeStep(step);
    RemoveStaleEntry(root, entry);
  }
  BeforeStep(step);
  WriteRecord(root, published);
  BeforeStep(step);
  if (staging_is_ours) fs::remove_all(staging, ec);
  BeforeStep(step);
  fs::remove(root / kCommitJournal, ec);
}

// Finishes the commit that `root`'s journal describes when its process is gone (or is this one:
// a commit that threw). Returns the pid of a live process that is still committing, else 0. A
// damaged journal is removed: it cannot say what to move.
pid_t FinishInterruptedCommit(const std::string& dir, const fs::path& root,
                              const std::vector<std::string>& inputs) {
  if (!Exists(root / kCommitJournal)) return 0;
  const std::optional<Journal> journal = ReadJournal(root);
  std::error_code ec;
  if (!journal) {
    fs::remove(root / kCommitJournal, ec);
    return 0;
  }
  const pid_t owner = StagingOwner(journal->staging);
  if (owner != ::getpid() && !ProcessIsGone(owner)) return owner;
  CheckEntriesAreNotInputs(dir, root, journal->files, inputs, "output");
  CheckEntriesAreNotInputs(dir, root, journal->removals, inputs, "earlier output");
  ApplyJournal(root, *journal, nullptr);
  return 0;
}

// Staging folders of runs that were killed (their process is gone), and the temporary files of a
// record or journal that a kill cut short. A journal's staging folder is kept: it holds files
// still to move.
void RemoveAbandonedStaging(const fs::path& dir) {
  const std::optional<Journal> journal = ReadJournal(dir);
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    pid_t owner = StagingOwner(name);
    for (const char* written_atomically : {kOutputRecord, kCommitJournal}) {
      // WriteFileAtomic's temporary: NAME.tmpPID_N.
      const std::string prefix = std::string(written_atomically) + ".tmp";
      if (name.rfind(prefix, 0) != 0) continue;
      const std::string rest = name.substr(prefix.size());
      const size_t underscore = rest.find('_');
      if (underscore != std::string::npos)
        owner = StagingOwner(kStagingPrefix + rest.substr(0, underscore));
    }
    if (owner <= 0 || owner == ::getpid() || !ProcessIsGone(owner)) continue;
    if (journal && name == journal->staging) continue;
    std::error_code ignored;
    fs::remove_all(it->path(), ignored);
  }
}

}  // namespace

void SetCommitStepHookForTests(CommitStepHookForTests hook) { commit_step_hook = hook; }

std::vector<std::string> RecordedOutputs(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return {};
  const fs::path root = fs::canonical(dir, ec);
  if (ec) return {};
  // While another live process commits, its journal is left to it and the record read as it is;
  // a folder this process cannot change (read-only) is read as it is too.
  try {
    FinishInterruptedCommit(dir, root, {});
  } catch (const Error&) {
  }
  std::vector<std::string> files = ReadRecord(root);
  files.erase(std::remove_if(files.begin(), files.end(),
                             [&](const std::string& f) { return !UnsafeReason(root, f).empty(); }),
              files.end());
  return files;
}

void CheckOutputFolder(const std::string& dir, const std::vector<std::string>& names,
                       bool overwrite, const std::vector<std::string>& inputs) {
  CheckOutputDirectory(dir);
  for (const std::string& name : names)
    if (!IsSafeEntry(name))
      Fail("output ", Printable(name), " in ", dir,
           ": is not a plain relative path of printable characters");
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return;
  const fs::path root = fs::canonical(dir, ec);
  if (ec) Fail("cannot resolve output directory ", dir, ": ", ec.message());
  if (!overwrite) {
    if (Exists(root / kOutputRecord) || Exists(root / kCommitJournal))
      Fail(dir, " holds the outputs of an earlier run (listed in ", kOutputRecord, " or ",
           kCommitJournal, "): pass --overwrite to replace them, or choose another output folder");
    for (const std::string& name : names)
      if (Exists(root / name))
        Fail(dir, " already has ", name,
             ": pass --overwrite to replace it, or choose another output folder");
  }
  for (const std::string& name : names) {
    const std::string reason = UnsafeReason(root, name);
    if (!reason.empty())
      Fail("output ", (fs::path(dir) / name).string(), ": ", reason,
           "; refusing to write through it or replace it");
    CheckNotAnInput((fs::path(dir) / name).string(), inputs, "output");
  }
  CheckEntriesAreNotInputs(dir, root, ReadRecord(root), inputs, "earlier output");
  if (const std::optional<Journal> journal = ReadJournal(root)) {
    CheckEntriesAreNotInputs(dir, root, journal->files, inputs, "output");
    CheckEntriesAreNotInputs(dir, root, journal->removals, inputs, "earlier output");
  }
}

OutputFolder::OutputFolder(const std::string& dir, const std::vector<std::string>& names,
                           bool overwrite, const std::vector<std::string>& inputs)
    : dir_(dir), inputs_(inputs) {
  CheckOutputFolder(dir, names, overwrite, inputs);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) Fail("cannot create directory ", dir, ": ", ec.message());
  const fs::path root = fs::canonical(dir, ec);
  if (ec) Fail("cannot resolve output directory ", dir, ": ", ec.message());
  real_dir_ = root.string();
  if (const pid_t owner = FinishInterruptedCommit(dir, root, inputs_))
    Fail(dir, ": another run (process ", owner,
         ") is publishing its outputs there; wait for it or choose another output folder");
  RemoveAbandonedStaging(root);
  staging_ = (fs::path(dir) / StagingName()).string();
  fs::remove_all(staging_, ec);
  fs::create_directory(staging_, ec);
  if (ec) Fail("cannot create directory ", staging_, ": ", ec.message());
}

OutputFolder::~OutputFolder() {
  // Once the journal is written its staging folder holds files the next run moves in.
  if (journal_written_ || staging_.empty()) return;
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

void OutputFolder::Commit(const std::vector<std::string>& files) {
  if (commit_started_) Fail("output folder ", dir_, ": committed twice");
  commit_started_ = true;
  const fs::path root(real_dir_), staging = root / StagingName();
  // Every check comes before the first change, so that an Error leaves the folder as it was.
  std::set<std::string> written;
  for (const std::string& file : files) {
    const std::string shown = (fs::path(dir_) / Printable(file)).string();
    if (!IsSafeEntry(file))
      Fail("output ", shown, ": is not a plain relative path of printable characters");
    if (!written.insert(file).second) Fail("output ", shown, ": listed twice");
    if (!IsRegularFile(staging / file) || !UnsafeReason(staging, file).empty())
      Fail("output ", shown, ": was not written as a file in ", staging_);
    const std::string reason = UnsafeReason(root, file);
    if (!reason.empty()) Fail("output ", shown, ": ", reason, "; refusing to write it");
    if (Exists(root / file) && !IsRegularFile(root / file))
      Fail("output ", shown, ": is not a file; refusing to replace it");
    CheckNotAnInput(shown, inputs_, "output");
  }
  for (const std::string& file : files)
    for (fs::path parent = fs::path(file).parent_path(); !parent.empty();
         parent = parent.parent_path())
      if (written.count(parent.string()))
        Fail("output ", parent.string(), " in ", dir_, ": listed both as a file and a folder");
  Journal journal{StagingName(), files, {}};
  for (const std::string& entry : ReadRecord(root))
    if (!written.count(entry)) journal.removals.push_back(entry);
  CheckEntriesAreNotInputs(dir_, root, journal.removals, inputs_, "earlier output");

  int step = 0;
  BeforeStep(&step);
  WriteJournal(root, journal);
  journal_written_ = true;
  ApplyJournal(root, journal, &step);
}

}  // namespace test3r
