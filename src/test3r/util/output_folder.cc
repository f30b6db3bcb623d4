#include "test3r/util/output_folder.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <system_error>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r {
namespace {

constexpr const char* kStagingPrefix = ".test3r-unfinished-";

bool IsPlainRelative(const std::string& path) {
  if (path.empty()) return false;
  const fs::path p(path);
  if (p.is_absolute() || p.has_root_name()) return false;
  for (const fs::path& part : p)
    if (part == ".." || part == "." || part.empty()) return false;
  return true;
}

// Staging folders of runs that were killed: their process is gone.
void RemoveAbandonedStaging(const fs::path& dir) {
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(kStagingPrefix, 0) != 0) continue;
    const std::string pid_text = name.substr(std::char_traits<char>::length(kStagingPrefix));
    // A pid has at most 7 digits (pid_max <= 2^22); longer names are not ours and would overflow.
    if (pid_text.empty() || pid_text.size() > 9 ||
        !std::all_of(pid_text.begin(), pid_text.end(),
                     [](unsigned char c) { return std::isdigit(c); }))
      continue;
    const pid_t pid = static_cast<pid_t>(std::stol(pid_text));
    if (pid == ::getpid() || ::kill(pid, 0) == 0 || errno != ESRCH) continue;
    std::error_code ignored;
    fs::remove_all(it->path(), ignored);
  }
}

}  // namespace

std::vector<std::string> RecordedOutputs(const std::string& dir) {
  const fs::path record = fs::path(dir) / kOutputRecord;
  std::error_code ec;
  if (!fs::is_regular_file(record, ec)) return {};
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadFile(record.string()));
  } catch (const nlohmann::json::exception&) {
    return {};  // a damaged record removes nothing
  }
  std::vector<std::string> files;
  if (!j.is_object() || !j.contains("files") || !j["files"].is_array()) return files;
  for (const auto& f : j["files"])
    if (f.is_string() && IsPlainRelative(f.get<std::string>()))
      files.push_back(f.get<std::string>());
  return files;
}

void CheckOutputFolder(const std::string& dir, const std::vector<std::string>& names,
                       bool overwrite) {
  CheckOutputDirectory(dir);
  if (overwrite) return;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return;
  if (fs::exists(fs::path(dir) / kOutputRecord, ec))
    Fail(dir, " holds the outputs of an earlier run (listed in ", kOutputRecord,
         "): pass --overwrite to replace them, or choose another output folder");
  for (const std::string& name : names) {
    if (fs::exists(fs::path(dir) / name, ec))
      Fail(dir, " already has ", name,
           ": pass --overwrite to replace it, or choose another output ", "folder");
  }
}

OutputFolder::OutputFolder(const std::string& dir, const std::vector<std::string>& names,
                           bool overwrite)
    : dir_(dir) {
  CheckOutputFolder(dir, names, overwrite);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) Fail("cannot create directory ", dir, ": ", ec.message());
  RemoveAbandonedStaging(dir);
  staging_ = (fs::path(dir) / (kStagingPrefix + std::to_string(::getpid()))).string();
  fs::remove_all(staging_, ec);
  fs::create_directory(staging_, ec);
  if (ec) Fail("cannot create directory ", staging_, ": ", ec.message());
}

OutputFolder::~OutputFolder() {
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

void OutputFolder::Commit(const std::vector<std::string>& files) {
  if (committed_) Fail("output folder ", dir_, ": committed twice");
  const fs::path dir(dir_), staging(staging_);
  std::error_code ec;
  // The earlier record goes first: an interrupted commit then leaves no record claiming a
  // complete set.
  const std::vector<std::string> earlier = RecordedOutputs(dir_);
  fs::remove(dir / kOutputRecord, ec);
  for (const std::string& file : files) {
    const fs::path target = dir / file;
    fs::create_directories(target.parent_path(), ec);
    if (ec) Fail("cannot create directory ", target.parent_path().string(), ": ", ec.message());
    fs::rename(staging / file, target, ec);
    if (ec) Fail("cannot move ", file, " into ", dir_, ": ", ec.message());
  }
  const std::set<std::string> written(files.begin(), files.end());
  for (const std::string& file : earlier) {
    if (written.count(file)) continue;
    const fs::path stale = dir / file;
    if (fs::is_regular_file(fs::symlink_status(stale, ec))) fs::remove(stale, ec);
    // Folders the earlier run made and that are now empty (depth/ of a run without maps).
    for (fs::path parent = stale.parent_path(); parent != dir && fs::is_empty(parent, ec) && !ec;
         parent = parent.parent_path())
      fs::remove(parent, ec);
  }
  WriteFileAtomic((dir / kOutputRecord).string(), nlohmann::json{{"files", files}}.dump(1) + "\n");
  committed_ = true;
  fs::remove_all(staging, ec);
}

}  // namespace test3r
