// test3r demo: renders a held-out synthetic scene (a style and focal range the bundled model never
// saw in training), reconstructs it with the bundled small DUSt3R without Test3R, with Test3R
// (deep prompts) and with Test3R-S (shallow), scores each against the ground truth and writes
// each reconstruction.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>

#include "commands.h"
#include "common.h"
#include "test3r/eval/runner.h"
#include "test3r/export/exporter.h"
#include "test3r/model/weights.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/synth/synth.h"
#include "test3r/util/error.h"

#ifndef TEST3R_DEFAULT_MODEL_DIR
#define TEST3R_DEFAULT_MODEL_DIR "models/test3r_small"
#endif

namespace fs = std::filesystem;

namespace test3r::cli {
namespace {

// The demo's defaults. The scene settings are the held-out domain of docs/results.md; the Test3R
// settings are the ones chosen there on separate validation scenes.
struct DemoArgs {
  std::string weights = TEST3R_DEFAULT_MODEL_DIR;
  std::string out = "demo_out";
  uint64_t scene_seed = 4242;
  std::string style = "pastel";
  int views = 5;
  std::vector<double> focal_range{1.2, 1.6};
  TuneFlags tune;
  model::RuntimeOptions runtime;
};

// Chosen on the validation scenes of docs/results.md (data seed 2), not on the test scenes.
void SetDemoTuneDefaults(ttt::TuneOptions* o) {
  o->lr = 1e-3;
  o->epochs = 1;
  o->accum = 2;
  o->prompt_length = 32;
  o->triplets.distinct_sources = true;
}

std::string Row(const std::string& method, const eval::ReconstructionMetrics& m) {
  std::ostringstream s;
  s << std::left << std::setw(18) << method << std::right << std::fixed << std::setprecision(4);
  for (double v : {m.acc, m.acc_med, m.comp, m.comp_med, m.nc, m.nc_med}) s << std::setw(9) << v;
  return s.str() + "\n";
}

void RunDemo(DemoArgs& a) {
  if (!fs::exists(fs::path(a.weights) / "model.safetensors") && !fs::is_regular_file(a.weights)) {
    Fail("demo: no model at ", a.weights, " (the bundled models/test3r_small; or give --weights)");
  }
  if (a.focal_range.size() != 2) Fail("--focal-range takes two numbers: MIN,MAX");
  model::ApplyThreads(a.runtime);
  model::Dust3r net = model::LoadModel(a.weights);
  model::PlaceModel(net, a.runtime);
  const int width = net->config().img_size[1];

  // 1. The held-out scene, in the synthetic dataset layout.
  synth::SynthOptions scene;
  scene.scenes = 1;
  scene.views = a.views;
  scene.seed = a.scene_seed;
  scene.style = synth::ParseStyle(a.style);
  scene.width = width;
  scene.height = width * 3 / 4;
  scene.focal_min = a.focal_range[0];
  scene.focal_max = a.focal_range[1];
  const std::string scene_dir = (fs::path(a.out) / "scene").string();
  fs::create_directories(scene_dir);
  synth::WriteDataset(scene, scene_dir);
  eval::DatasetOptions data;
  data.root = scene_dir;
  data.size = width;
  const eval::EvalScene truth = eval::Dataset::Open(eval::DatasetKind::kSynthetic, data)->Load(0);
  std::cout << "scene: " << a.views << " views " << scene.width << "x" << scene.height << ", style "
            << a.style << ", focal " << a.focal_range[0] << "-" << a.focal_range[1]
            << " image widths, seed " << a.scene_seed << " -> " << scene_dir << "\n";

  // 2. Reconstruct three times: the network as it is, then with deep (Test3R) and shallow
  // (Test3R-S) prompts tuned on this scene, each from fresh zero prompts.
  recon::ReconstructOptions recon;
  recon.size = width;
  recon.align.schedule = "linear";  // Test3R's evaluation setting
  eval::EvalOptions scoring;
  scoring.dataset = eval::DatasetKind::kSynthetic;
  std::string table;
  std::ostringstream header;
  header << std::left << std::setw(18) << "method" << std::right;
  for (const char* c : {"Acc", "Acc-med", "Comp", "Comp-med", "NC", "NC-med"})
    header << std::setw(9) << c;
  struct Run {
    std::string dir, label;
    std::optional<model::PromptVariant> variant;
  };
  const std::vector<Run> runs = {{"dust3r", "DUSt3R", std::nullopt},
                                 {"test3r", "DUSt3R + Test3R", model::PromptVariant::kDeep},
                                 {"test3r_s", "DUSt3R + Test3R-S", model::PromptVariant::kShallow}};
  for (const Run& run : runs) {
    recon::ReconstructHooks hooks;
    if (run.variant) {
      ttt::TuneOptions tune = ResolveTuneFlags(a.tune);
      tune.variant = *run.variant;
      std::cout << run.label << ": " << model::ToString(tune.variant) << " prompts, Np "
                << tune.prompt_length << ", lr " << tune.lr << ", " << tune.epochs << " epoch(s)\n";
      hooks.before_inference = TuningHook(tune);
    }
    net->clear_prompts();
    const recon::ReconstructResult r = recon::ReconstructImages(net, truth.images, recon, hooks);
    net->clear_prompts();
    const eval::SceneResult score =
        eval::ScoreScene(eval::DatasetKind::kSynthetic, truth, r.scene, scoring);
    if (!score.ok) {
      std::cerr << run.label << ": the reconstruction cannot be scored: " << score.error << "\n";
      table += run.label + "  (failed)\n";
      continue;
    }
    exporter::ExportOptions exports;
    exports.colmap = false;
    const std::string dir = (fs::path(a.out) / run.dir).string();
    exporter::ExportScene(r.scene, r.images, dir, exports);
    std::cout << run.label << ": " << std::setprecision(3)
              << r.seconds.ttt + r.seconds.inference + r.seconds.alignment << " s -> " << dir
              << "/{scene.ply,scene.glb,cameras.json,...}\n";
    table += Row(run.label, score.reconstruction);
  }
  std::cout << "\n"
            << header.str() << "\n"
            << table
            << "(Acc / Comp: mean and median distances after the protocol's normalisation, lower "
               "is better; NC: normal consistency, higher is better)\n";
}

}  // namespace

void RegisterDemo(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  SetDemoTuneDefaults(&args->tune.options);
  CLI::App* cmd = app.add_subcommand(
      "demo",
      "reconstruct a held-out synthetic scene with the bundled model, without Test3R, with "
      "Test3R and with Test3R-S, and score all three");
  cmd->add_option("--out", args->out, "output directory")->capture_default_str();
  cmd->add_option("--weights", args->weights, "model directory or file")->capture_default_str();
  cmd->add_option("--scene-seed", args->scene_seed, "seed of the rendered scene")
      ->capture_default_str();
  cmd->add_option("--style", args->style, "scene style (mixed is the training style)")
      ->capture_default_str();
  cmd->add_option("--views", args->views, "views of the scene")->capture_default_str();
  cmd->add_option("--focal-range", args->focal_range, "MIN,MAX focal in image widths")
      ->delimiter(',')
      ->expected(2)
      ->capture_default_str();
  AddTuneFlags(*cmd, &args->tune, "ttt-");
  AddRuntimeFlags(*cmd, &args->runtime);
  cmd->callback([args] { RunDemo(*args); });
}

}  // namespace test3r::cli
