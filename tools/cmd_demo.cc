// test3r demo: the bundled model on a held-out synthetic scene, without and with Test3R.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <memory>
#include <optional>

#include "commands.h"
#include "output.h"
#include "runtime_flags.h"
#include "test3r/demo/demo.h"
#include "test3r/util/error.h"
#include "tuning_flags.h"

#ifndef TEST3R_DEFAULT_MODEL_DIR
#define TEST3R_DEFAULT_MODEL_DIR "models/test3r_small"
#endif

namespace fs = std::filesystem;

namespace test3r::cli {
namespace {

struct DemoArgs {
  std::string weights = TEST3R_DEFAULT_MODEL_DIR;
  demo::DemoOptions options;
  std::vector<double> focal_range;
  TuneFlags tune;
  model::RuntimeOptions runtime;
};

void RunDemo(DemoArgs& a) {
  if (!fs::exists(fs::path(a.weights) / "model.safetensors") && !fs::is_regular_file(a.weights))
    Fail("demo: no model at ", a.weights, " (the bundled models/test3r_small; or give --weights)");
  if (a.focal_range.size() != 2) Fail("--focal-range takes two numbers: MIN,MAX");
  demo::DemoOptions& o = a.options;
  o.focal_min = a.focal_range[0];
  o.focal_max = a.focal_range[1];
  o.tune = a.tune.Resolve();
  model::Dust3r net = MakeModel({a.weights, "", 0}, a.runtime);

  std::optional<ProgressBar> bar;
  demo::DemoHooks hooks;
  hooks.reconstruct.ttt_progress = TuningProgress(&bar);
  hooks.reconstruct.inference_progress = [&](int, int) { EndBar(&bar); };
  hooks.scene_ready = [&](const demo::DemoResult& r) {
    std::cout << "scene: " << o.views << " views " << r.scene.width << "x" << r.scene.height
              << ", style " << o.style << ", focal " << o.focal_min << "-" << o.focal_max
              << " image widths, seed " << o.scene_seed << " -> " << r.scene_dir << "\n";
  };
  hooks.run_started = [&](const demo::DemoRun& run) {
    if (!run.tune) return;
    std::cout << run.label << ": " << model::ToString(run.tune->variant) << " prompts, Np "
              << run.tune->prompt_length << ", lr " << run.tune->lr << ", " << run.tune->epochs
              << " epoch(s)\n";
  };
  hooks.run_finished = [&](const demo::DemoRun& run, const recon::ReconstructResult& r) {
    if (r.tuning) PrintTuning(*r.tuning, *run.tune);
    if (!run.ok) {
      std::cerr << run.label << ": the reconstruction cannot be scored: " << run.error << "\n";
      return;
    }
    std::cout << run.label << ": " << std::setprecision(3) << run.seconds << " s -> " << run.dir
              << "/{scene.ply,scene.glb,cameras.json,...}\n";
  };
  const demo::DemoResult r = demo::RunDemo(net, o, hooks);
  std::cout << "\n"
            << demo::FormatDemoTable(r)
            << "(Acc / Comp: mean and median distances after the protocol's normalisation, lower "
               "is better; NC: normal consistency, higher is better)\n";
  if (!r.page.empty())
    std::cout << "open " << r.page << " in a browser to see the three reconstructions\n";
}

}  // namespace

void RegisterDemo(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  demo::DemoOptions& o = args->options;
  args->tune.options = o.tune;
  args->focal_range = {o.focal_min, o.focal_max};
  CLI::App* cmd = app.add_subcommand(
      "demo",
      "reconstruct a held-out synthetic scene with the bundled model, without Test3R, with "
      "Test3R and with Test3R-S, and score all three");
  cmd->add_option("--out", o.out_dir, "output directory")->capture_default_str();
  cmd->add_option("--weights", args->weights, "model directory or file")->capture_default_str();
  cmd->add_option("--scene-seed", o.scene_seed, "seed of the rendered scene")
      ->capture_default_str();
  cmd->add_option("--style", o.style, "scene style (mixed is the training style)")
      ->capture_default_str();
  cmd->add_option("--views", o.views, "views of the scene")->capture_default_str();
  cmd->add_option("--focal-range", args->focal_range, "MIN,MAX focal in image widths")
      ->delimiter(',')
      ->expected(2)
      ->capture_default_str();
  cmd->add_flag(
      "--no-viewer", [args](int64_t n) { args->options.viewer = n == 0; },
      "do not write the browser pages (index.html, viewer.html)");
  cmd->add_option("--viewer-points", o.viewer_points, "at most this many points per page scene")
      ->capture_default_str();
  AddTuneFlags(*cmd, &args->tune, "ttt-");
  AddRuntimeFlags(*cmd, &args->runtime);
  cmd->callback([args] { RunDemo(*args); });
}

}  // namespace test3r::cli
