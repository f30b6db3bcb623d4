#include "test3r/eval/merge.h"

#include <filesystem>
#include <map>
#include <sstream>

#include "test3r/io/json.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::eval {

namespace {

struct ShardRun {
  std::string dir;  // as the user named it (for messages)
  fs::path dataset_dir;
  nlohmann::json run;  // run.json
  Shard shard;
};

ShardRun ReadShard(const std::string& dir, const fs::path& dataset_dir) {
  const std::string file = (dataset_dir / "run.json").string();
  ShardRun s{dir, dataset_dir, io::ReadJsonFile(file), {}};
  try {
    s.run.at("dataset").get<std::string>();
    s.run.at("method").get<std::string>();
    s.run.at("settings").at("dataset").get<std::string>();
    s.run.at("scenes").get<std::vector<std::string>>();
    s.shard = ParseShard(s.run.at("shard").get<std::string>());
  } catch (const std::exception& e) {
    Fail(file, ": not an eval run.json (", std::string(e.what()).substr(0, 120), ")");
  }
  return s;
}

// dataset name -> its run, for one shard dir.
std::map<std::string, ShardRun> ShardRuns(const std::string& dir) {
  if (!fs::is_directory(dir)) Fail(dir, ": not a directory");
  std::vector<fs::path> dataset_dirs;
  if (fs::exists(fs::path(dir) / "run.json")) {
    dataset_dirs.push_back(dir);
  } else {
    for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
      if (e.is_directory() && fs::exists(e.path() / "run.json")) dataset_dirs.push_back(e.path());
    }
  }
  if (dataset_dirs.empty()) Fail(dir, ": no eval results (no run.json; is it an eval --out?)");
  std::map<std::string, ShardRun> runs;
  for (const fs::path& d : dataset_dirs) {
    ShardRun run = ReadShard(dir, d);
    runs.emplace(run.run.at("dataset").get<std::string>(), std::move(run));
  }
  return runs;
}

std::string DifferingKey(const nlohmann::json& a, const nlohmann::json& b) {
  for (const auto& item : a.items()) {
    if (!b.contains(item.key()) || b.at(item.key()) != item.value()) return item.key();
  }
  for (const auto& item : b.items()) {
    if (!a.contains(item.key())) return item.key();
  }
  return "";
}

// scene -> its row of a per-scene CSV of the shard (timings.csv, ttt.csv); none when the file is
// missing.
std::map<std::string, std::string> SceneRows(const fs::path& dataset_dir, const char* name) {
  std::map<std::string, std::string> rows;
  const fs::path file = dataset_dir / name;
  if (!fs::exists(file)) return rows;
  std::istringstream in(ReadFile(file.string()));
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) rows[line.substr(0, line.find(','))] = line;
  return rows;
}

EvalSummary MergeDataset(const std::vector<ShardRun>& shards, const std::string& out_dir) {
  const ShardRun& first = shards.front();
  const nlohmann::json& settings = first.run.at("settings");
  const std::vector<std::string> scenes = first.run.at("scenes").get<std::vector<std::string>>();
  const DatasetKind kind = ParseDatasetKind(settings.at("dataset").get<std::string>());
  const fs::path out = fs::path(out_dir) / DatasetName(kind);
  for (const ShardRun& s : shards) {
    const std::string key = DifferingKey(settings, s.run.at("settings"));
    if (!key.empty())
      Fail(s.dir, ": other settings than ", first.dir, " (", key,
           "); merge only shards of one run");
    if (s.run.at("scenes") != first.run.at("scenes"))
      Fail(s.dir, ": another scene list than ", first.dir);
  }
  const int total = static_cast<int>(scenes.size());
  std::vector<const ShardRun*> owner(scenes.size(), nullptr);
  std::vector<SceneResult> results(scenes.size());
  std::vector<std::string> records(scenes.size());
  std::vector<std::string> timings(scenes.size()), tuning(scenes.size());
  for (const ShardRun& s : shards) {
    const std::map<std::string, std::string> rows = SceneRows(s.dataset_dir, "timings.csv");
    const std::map<std::string, std::string> ttt_rows = SceneRows(s.dataset_dir, "ttt.csv");
    for (const int i : ShardScenes(total, s.shard)) {
      if (owner[i] != nullptr)
        Fail(s.dir, ": scene ", scenes[i], " is also in ", owner[i]->dir, " (shard ",
             owner[i]->run.at("shard").get<std::string>(), ")");
      owner[i] = &s;
      const fs::path file = s.dataset_dir / "scenes" / SceneFileName(scenes[i]);
      if (!fs::exists(file))
        Fail(s.dir, ": no result for scene ", scenes[i], " (", file.string(),
             "); finish the shard with eval --resume");
      records[i] = ReadFile(file.string());
      std::string why;
      std::optional<SceneResult> r = ParseSceneRecord(records[i], kind, scenes[i], settings, &why);
      if (!r) Fail(file.string(), ": ", why);
      results[i] = *r;
      const auto row = rows.find(scenes[i]);
      if (row != rows.end()) timings[i] = row->second;
      const auto ttt_row = ttt_rows.find(scenes[i]);
      if (ttt_row != ttt_rows.end()) tuning[i] = ttt_row->second;
    }
  }
  for (int i = 0; i < total; ++i) {
    if (owner[i] == nullptr)
      Fail("scene ", scenes[i], " is in none of the ", shards.size(), " shard dirs (", first.dir,
           ", ...): a shard is missing");
  }
  std::error_code ec;
  fs::create_directories(out / "scenes", ec);
  if (ec) Fail("cannot create ", (out / "scenes").string(), ": ", ec.message());
  std::string timing_csv = kTimingsCsvHeader;
  for (int i = 0; i < total; ++i) {
    WriteFileAtomic((out / "scenes" / SceneFileName(scenes[i])).string(), records[i]);
    if (!timings[i].empty()) timing_csv += timings[i] + "\n";
  }
  WriteFileAtomic((out / "timings.csv").string(), timing_csv);
  // Test3R's per-scene consistency (model_eval's ttt.csv), when the shards tuned.
  std::string ttt_csv = kTuningCsvHeader;
  bool tuned = false;
  for (const std::string& row : tuning)
    if (!row.empty()) ttt_csv += row + "\n", tuned = true;
  if (tuned) WriteFileAtomic((out / "ttt.csv").string(), ttt_csv);
  nlohmann::json run = first.run;
  run["shard"] = "0/1";
  WriteFileAtomic((out / "run.json").string(), io::DumpJson(run) + "\n");
  EvalSummary summary =
      Summarize(kind, first.run.at("method").get<std::string>(), std::move(results));
  WriteSummary(summary, out_dir);
  return summary;
}

}  // namespace

std::vector<EvalSummary> MergeShards(const std::vector<std::string>& shard_dirs,
                                     const std::string& out_dir) {
  if (shard_dirs.empty()) Fail("eval-merge: no shard dirs given");
  std::vector<std::map<std::string, ShardRun>> found;
  for (const std::string& dir : shard_dirs) found.push_back(ShardRuns(dir));
  std::map<std::string, std::vector<ShardRun>> by_dataset;
  for (size_t k = 0; k < shard_dirs.size(); ++k) {
    for (size_t other = 0; other < shard_dirs.size(); ++other) {
      for (const auto& entry : found[other]) {
        if (found[k].count(entry.first) == 0)
          Fail(shard_dirs[k], ": no ", entry.first, " results (", shard_dirs[other], " has them)");
      }
    }
    for (auto& [dataset, run] : found[k]) by_dataset[dataset].push_back(std::move(run));
  }
  std::vector<EvalSummary> summaries;
  for (const auto& [dataset, shards] : by_dataset) {
    const fs::path out = fs::path(out_dir) / dataset;
    for (const ShardRun& s : shards) {
      std::error_code ec;
      if (fs::exists(out) && fs::equivalent(out, s.dataset_dir, ec))
        Fail(out_dir, ": is the shard dir ", s.dir, "; merge into another folder");
    }
    summaries.push_back(MergeDataset(shards, out_dir));
  }
  return summaries;
}

}  // namespace test3r::eval
