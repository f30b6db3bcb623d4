#include "test3r/demo/demo.h"

#include <filesystem>
#include <iomanip>
#include <sstream>

#include "test3r/eval/datasets.h"
#include "test3r/eval/runner.h"
#include "test3r/exporter/exporter.h"
#include "test3r/util/error.h"

namespace fs = std::filesystem;

namespace test3r::demo {

ttt::TuneOptions DemoOptions::DefaultTuning() {
  ttt::TuneOptions o;
  o.lr = 1e-3;
  o.epochs = 1;
  o.accum = 2;
  o.prompt_length = 32;
  o.triplets.distinct_sources = true;
  return o;
}

DemoResult RunDemo(model::Dust3r& net, const DemoOptions& options, const DemoHooks& hooks) {
  const model::InputSize input = net->config().Input();
  DemoResult result;
  // 1. The held-out scene, in the synthetic dataset layout, at the model's input size.
  synth::SynthOptions& scene = result.scene;
  scene.scenes = 1;
  scene.views = options.views;
  scene.seed = options.scene_seed;
  scene.style = synth::ParseStyle(options.style);
  scene.width = input.size;
  scene.height = input.size * 3 / 4;
  scene.focal_min = options.focal_min;
  scene.focal_max = options.focal_max;
  result.scene_dir = (fs::path(options.out_dir) / "scene").string();
  fs::create_directories(result.scene_dir);
  synth::WriteDataset(scene, result.scene_dir);
  eval::DatasetOptions data;
  data.root = result.scene_dir;
  data.size = input.size;
  data.patch_size = input.patch_size;
  const eval::EvalScene truth = eval::Dataset::Open(eval::DatasetKind::kSynthetic, data)->Load(0);
  if (hooks.scene_ready) hooks.scene_ready(result);

  // 2. Three reconstructions: the network as it is, then with deep (Test3R) and shallow
  // (Test3R-S) prompts tuned on this scene, each from fresh zero prompts.
  recon::ReconstructOptions recon;
  recon.align.schedule = "linear";  // Test3R's evaluation setting
  eval::EvalOptions scoring;
  scoring.dataset = eval::DatasetKind::kSynthetic;
  struct Variant {
    const char* dir;
    const char* label;
    std::optional<model::PromptVariant> prompts;
  };
  for (const Variant& v :
       {Variant{"dust3r", "DUSt3R", std::nullopt},
        Variant{"test3r", "DUSt3R + Test3R", model::PromptVariant::kDeep},
        Variant{"test3r_s", "DUSt3R + Test3R-S", model::PromptVariant::kShallow}}) {
    DemoRun run;
    run.label = v.label;
    run.dir = (fs::path(options.out_dir) / v.dir).string();
    if (v.prompts) {
      run.tune = options.tune;
      run.tune->variant = *v.prompts;
    }
    if (hooks.run_started) hooks.run_started(run);
    recon.ttt = run.tune;
    net->clear_prompts();
    const recon::ReconstructResult r =
        recon::Reconstruct(&net, {{}, truth.images, {}}, recon, hooks.reconstruct);
    net->clear_prompts();
    run.seconds = r.seconds.ttt + r.seconds.inference + r.seconds.alignment;
    const eval::SceneResult score =
        eval::ScoreScene(eval::DatasetKind::kSynthetic, truth, r.scene, scoring);
    run.ok = score.ok;
    run.error = score.error;
    run.metrics = score.reconstruction;
    run.depth = score.view_depth;
    if (run.ok) result.constant_depth = score.constant_depth;  // the same for every run
    if (run.ok) {
      exporter::ExportOptions exports;
      exports.colmap = false;
      exporter::ExportScene(r.scene, r.images, run.dir, exports);
    }
    result.runs.push_back(run);
    if (hooks.run_finished) hooks.run_finished(result.runs.back(), r);
  }
  return result;
}

std::string FormatDemoTable(const DemoResult& result) {
  std::ostringstream t;
  t << std::left << std::setw(18) << "method" << std::right;
  for (const char* c : {"Acc", "Acc-med", "Comp", "Comp-med", "NC", "NC-med", "AbsRel", "d<1.25"})
    t << std::setw(9) << c;
  t << "\n" << std::fixed << std::setprecision(4);
  for (const DemoRun& run : result.runs) {
    if (!run.ok) {
      t << run.label << "  (failed)\n";
      continue;
    }
    const eval::ReconstructionMetrics& m = run.metrics;
    t << std::left << std::setw(18) << run.label << std::right;
    for (double v : {m.acc, m.acc_med, m.comp, m.comp_med, m.nc, m.nc_med, run.depth.abs_rel,
                     run.depth.delta_1_25})
      t << std::setw(9) << v;
    t << "\n";
  }
  // A constant depth has no point cloud to score: only its depth columns.
  t << std::left << std::setw(18) << "constant depth" << std::right;
  for (int k = 0; k < 6; ++k) t << std::setw(9) << "-";
  for (double v : {result.constant_depth.abs_rel, result.constant_depth.delta_1_25})
    t << std::setw(9) << v;
  t << "\n";
  return t.str();
}

}  // namespace test3r::demo
