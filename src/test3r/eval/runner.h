#pragma once

// The evaluation loop: per scene, load the dataset's views, reconstruct them with a caller-given
// function (the network + alignment, with or without test-time training), score the result
// against the ground truth, and collect the paper's tables. A failing scene is recorded with its
// error and the others go on.

#include <functional>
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

struct EvalOptions {
  DatasetKind dataset = DatasetKind::kSevenScenes;
  DatasetOptions data;
  ReconstructionOptions reconstruction;  // ICP threshold 0.1 (Test3R's 7Scenes / NRGBD value)
  DepthOptions depth;                    // median alignment, clip [0.1, 100], tau 1.03
  // Per-scene JSON, results.csv, summary.json and table.txt go to out_dir/<dataset>/ ("": none).
  std::string out_dir;
  std::string method = "test3r";  // the row label of the tables
};

struct SceneResult {
  std::string scene;
  bool ok = false;
  std::string error;  // when !ok
  int views = 0;
  double seconds = 0;                    // load + reconstruction + scoring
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

// Called before each scene (result == nullptr) and after it.
using SceneProgress =
    std::function<void(int index, int total, const std::string& scene, const SceneResult* result)>;

EvalSummary RunEvaluation(const EvalOptions& options, const ReconstructFn& reconstruct,
                          const SceneProgress& progress = {});

// The paper's table layout for the summary: Table 1 (Acc / Comp / NC, mean and median, then the
// per-view depth metrics, and a "constant depth" row with the reference's depth metrics) or
// Table 2 (rel and tau per dataset, then their average).
std::string FormatTable(const EvalSummary& summary);
// results.csv: one row per scene (failed scenes keep their error).
std::string ResultsCsv(const EvalSummary& summary);
// out_dir/<dataset>/{results.csv, summary.json, table.txt}; the per-scene JSON files are written
// by RunEvaluation as each scene finishes.
void WriteSummary(const EvalSummary& summary, const std::string& out_dir);

}  // namespace test3r::eval
