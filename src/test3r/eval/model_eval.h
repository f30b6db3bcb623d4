#pragma once

// Evaluating a model: RunEvaluation with every scene reconstructed by recon::Reconstruct at the
// model's input size; Test3R with fresh prompts per scene (at the paper's per-dataset learning
// rate unless one was chosen), or prompts saved earlier loaded per scene; the Test3R consistency of
// every scene is kept and written to <out>/<dataset>/ttt.csv.

#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "test3r/eval/runner.h"
#include "test3r/model/dust3r.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/util/options.h"

namespace test3r::eval {

struct ModelEvalOptions {
  recon::ReconstructOptions recon;  // recon.ttt set: Test3R on every scene
  bool paper_lr = true;             // with recon.ttt: the paper's learning rate for the dataset
  std::string load_prompts_dir;     // <scene>.safetensors (PromptFileName) to use without tuning
  std::string save_prompts_dir;     // with recon.ttt: every scene's tuned prompts go there

  // recon.ttt with the learning rate this dataset gets.
  ttt::TuneOptions Tuning(DatasetKind dataset) const;
  // OptionError (load_prompts_dir, save_prompts_dir, data.max_views, ...) for a bad value,
  // combination or folder, here or in the evaluation's options.
  void Validate(const EvalOptions& eval) const;
};

// root and out (required), the dataset's selection (scenes, max-views, keyframe-every, split,
// sample-list), icp-threshold, method, resume, and the prompt folders (load-prompts,
// save-prompts).
OptionTable EvalOptionTable(EvalOptions* eval, ModelEvalOptions* model);

struct SceneTuning {
  std::string scene;
  int triplets = 0;
  double consistency_before = 0, consistency_after = 0;
  double seconds = 0;
};

struct ModelEvalResult {
  EvalSummary summary;
  std::vector<SceneTuning> tuning;  // scenes tuned with Test3R, in order
  double mean_consistency_before = 0, mean_consistency_after = 0;
};

// "chess/seq-03" -> "chess_seq-03.safetensors"
std::string PromptFileName(const std::string& scene);

ModelEvalResult EvaluateModel(model::Dust3r& net, EvalOptions options,
                              const ModelEvalOptions& model_options,
                              const SceneProgress& progress = {},
                              const recon::ReconstructHooks& hooks = {});

// A scene's outcome in a few words: "acc 0.1234" (Table 1), "rel 0.12" (Table 2), "FAILED",
// "skipped (done)".
std::string SceneStatus(const SceneResult& result, DatasetKind dataset);

// The Test3R consistency line (when tuned), the table and the files written under out_dir.
std::string DescribeModelEval(const ModelEvalResult& result, const EvalOptions& options);

// What `test3r eval` shows on a terminal: one progress bar with the current scene and its stage
// (Test3R triplets, alignment iterations), and a line on `err` for each re-run, skipped or failed
// scene. Pass progress() and hooks() to EvaluateModel, then Finish().
class EvalTextProgress {
 public:
  EvalTextProgress(const std::string& label, int scenes, int align_iterations, DatasetKind dataset,
                   std::ostream& err);
  ~EvalTextProgress();
  EvalTextProgress(const EvalTextProgress&) = delete;
  EvalTextProgress& operator=(const EvalTextProgress&) = delete;

  SceneProgress progress();
  recon::ReconstructHooks hooks();
  void Finish();

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace test3r::eval
