#pragma once

// The evaluation loop: per scene, load the dataset's views, reconstruct them with a caller-given
// function (the network + alignment, with or without test-time training), score the result
// against the ground truth, and collect the paper's tables. A failing scene is recorded with its
// error and the others go on. Every scene's result is written to its own file as it finishes, with
// the run's settings, so that a killed run can be resumed and a run split into shards (on several
// machines) can be merged into the tables of one run (eval/merge.h).

#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "test3r/align/global_aligner.h"
#include "test3r/eval/datasets.h"
#include "test3r/eval/metrics.h"
#include "test3r/image/image.h"

namespace test3r::eval {

// What the reconstruction function is told about the scene (e.g. to pick per-dataset
// test-time-training settings, as the paper does).
struct SceneContext {
  DatasetKind dataset = DatasetKind::kSevenScenes;
  std::string scene;
  int index = 0;
  int total = 0;
};

// Images (network inputs, in the dataset's order) -> the aligned scene: poses, pts3d (world) and
// depthmaps per image, at the images' resolution.
using ReconstructFn =
    std::function<align::Scene(std::vector<image::Image> images, const SceneContext& context)>;

// Scenes index, index + count, index + 2 count, ... of the dataset's scene list.
struct Shard {
  int index = 0;
  int count = 1;
};
// "K/N" with 0 <= K < N; OptionError (shard) otherwise.
Shard ParseShard(const std::string& text);
// The dataset indices of `shard` among `total` scenes.
std::vector<int> ShardScenes(int total, const Shard& shard);

struct EvalOptions {
  DatasetKind dataset = DatasetKind::kSevenScenes;
  DatasetOptions data;
  ReconstructionOptions reconstruction;  // ICP threshold 0.1 (Test3R's 7Scenes / NRGBD value)
  DepthOptions depth;                    // median alignment, clip [0.1, 100], tau 1.03
  // Per-scene JSON, results.csv, summary.json and table.txt go to out_dir/<dataset>/ ("": none).
  std::string out_dir;
  std::string method = "test3r";  // the row label of the tables
  // What else decides the results (model, input size, alignment, Test3R, ...), as key -> value;
  // RunEvaluation adds the dataset, the method and the data and metric options. Every scene's file
  // records them: resume and eval-merge use only results of the same settings.
  nlohmann::json settings = nlohmann::json::object();
  // Scenes whose file (out_dir) holds a complete result of the same settings are read, not re-run.
  bool resume = false;
  Shard shard;
};

struct SceneResult {
  std::string scene;
  bool ok = false;
  std::string error;  // when !ok
  int views = 0;
  double seconds = 0;        // load + reconstruction + scoring (timings.csv; 0 when resumed)
  bool resumed = false;      // read from the scene's file of an earlier run, not re-run
  std::string rerun_reason;  // with resume: why the earlier file was not used ("" if none)
  ReconstructionMetrics reconstruction;  // Table 1 datasets
  // Table 1 datasets: each view's predicted depth against its ground truth (EvaluateViewDepth),
  // averaged over the views; and the same for a constant depth per view, the "no skill" reference.
  ViewDepthMetrics view_depth, constant_depth;
  DepthMetrics depth;  // Table 2 datasets
};

struct EvalSummary {
  DatasetKind dataset = DatasetKind::kSevenScenes;
  std::string method;
  std::vector<SceneResult> scenes;
  int succeeded = 0;
  // Means over the scenes that succeeded (the official scripts average per scene; NaN values of
  // the depth metrics are skipped like pandas' mean).
  ReconstructionMetrics reconstruction;
  ViewDepthMetrics view_depth, constant_depth;
  DepthMetrics depth;
};

// Scores one reconstruction: Table 1 (NormalizeScaleShift + EvaluateReconstruction, and each
// view's depth, align::Scene::depthmaps or else z of pts3d in the view's predicted camera, by
// EvaluateViewDepth against the view's ground-truth depth) or Table 2
// (the key view's depth, z in its own camera, mapped onto the original-resolution ground truth by
// nearest neighbour, then EvaluateDepth; ground-truth pixels outside the network's crop are left
// out). Error when the scene does not match the ground truth's views or sizes.
SceneResult ScoreScene(DatasetKind kind, const EvalScene& truth, const align::Scene& prediction,
                       const EvalOptions& options);

// Called before each scene (result == nullptr) and after it; index counts the scenes of this
// run (its shard), total is their number.
using SceneProgress =
    std::function<void(int index, int total, const std::string& scene, const SceneResult* result)>;

// The shard's scenes, each reconstructed, scored and written to out_dir/<dataset>/scenes/ (or, with
// resume, read back from there), then the tables (WriteSummary), timings.csv (seconds and resident
// memory per scene) and run.json (settings, shard and the dataset's whole scene list).
EvalSummary RunEvaluation(const EvalOptions& options, const ReconstructFn& reconstruct,
                          const SceneProgress& progress = {});

// The settings RunEvaluation records: options.settings plus the dataset, method, data and metric
// options.
nlohmann::json RunSettings(const EvalOptions& options);

// The per-scene file: "chess/seq-03" -> "chess_seq-03.json" in <dataset dir>/scenes/.
std::string SceneFileName(const std::string& scene);
// Its contents: the result and the settings. Resume and eval-merge rebuild the tables from these
// files, so every field the tables use is written here and read back by ParseSceneRecord.
std::string SceneRecordJson(DatasetKind kind, const SceneResult& result,
                            const nlohmann::json& settings);
// The result when `text` is a complete record of `scene` made with `settings`; nullopt otherwise,
// with *why saying what is wrong (not JSON, a missing key, another scene, other settings).
std::optional<SceneResult> ParseSceneRecord(const std::string& text, DatasetKind kind,
                                            const std::string& scene,
                                            const nlohmann::json& settings, std::string* why);

// The summary of these results (means over the scenes that succeeded), in their order.
EvalSummary Summarize(DatasetKind kind, const std::string& method, std::vector<SceneResult> scenes);

// The paper's table layout for the summary: Table 1 (Acc / Comp / NC, mean and median, then the
// per-view depth metrics, and a "constant depth" row with the reference's depth metrics) or
// Table 2 (rel and tau per dataset, then their average).
std::string FormatTable(const EvalSummary& summary);
// results.csv: one row per scene (failed scenes keep their error). Nothing in the tables depends on
// the wall clock: they are byte-identical for the same results (timings.csv has the seconds).
std::string ResultsCsv(const EvalSummary& summary);
// out_dir/<dataset>/{results.csv, summary.json, table.txt}; the per-scene JSON files are written
// by RunEvaluation as each scene finishes.
void WriteSummary(const EvalSummary& summary, const std::string& out_dir);
// The table, then the files of out_dir/<dataset>/ that an evaluation (or eval-merge) wrote.
std::string DescribeSummary(const EvalSummary& summary, const std::string& out_dir);

// The headers of the per-scene CSVs beside the tables: timings.csv (RunEvaluation) and ttt.csv
// (EvaluateModel with Test3R); eval-merge joins their rows.
inline constexpr const char* kTimingsCsvHeader = "scene,status,seconds,resident_mb\n";
inline constexpr const char* kTuningCsvHeader =
    "scene,triplets,consistency_before,consistency_after,seconds\n";

}  // namespace test3r::eval
