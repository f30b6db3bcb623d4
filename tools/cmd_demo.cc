// test3r demo: the bundled model on a held-out synthetic scene, without and with Test3R.

#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>

#include "commands.h"
#include "output.h"
#include "runtime_flags.h"
#include "test3r/demo/demo.h"
#include "test3r/synth/synth.h"
#include "test3r/util/error.h"

#ifndef TEST3R_DEFAULT_MODEL_DIR
#define TEST3R_DEFAULT_MODEL_DIR "models/test3r_small"
#endif

namespace fs = std::filesystem;

namespace test3r::cli {
namespace {

struct DemoArgs {
  std::string weights = TEST3R_DEFAULT_MODEL_DIR;
  demo::DemoOptions options;
  std::string scenes = "both";
  // Overrides of every chosen scene's preset (demo::DemoScenes).
  std::optional<uint64_t> scene_seed;
  std::optional<std::string> style;
  std::vector<double> focal_range;
  ttt::TuneRequest tune;
  model::RuntimeOptions runtime = model::RuntimeOptions::Fp32();
};

void RunDemo(DemoArgs& a) {
  if (!fs::exists(fs::path(a.weights) / "model.safetensors") && !fs::is_regular_file(a.weights))
    Fail("demo: no model at ", a.weights, " (the bundled models/test3r_small; or give --weights)");
  a.options.tune = a.tune.Resolve();
  std::vector<demo::DemoOptions> scenes = demo::DemoScenes(a.scenes, a.options);
  for (demo::DemoOptions& o : scenes) {
    if (a.scene_seed) o.scene_seed = *a.scene_seed;
    if (a.style) o.style = *a.style;
    if (!a.focal_range.empty()) {
      o.focal_min = a.focal_range[0];
      o.focal_max = a.focal_range[1];
    }
    synth::ParseStyle(o.style);  // a bad --style fails before the model loads
  }
  model::Dust3r net = MakeModel({a.weights, "", 0, ""}, a.runtime);
  std::cout << "runtime: " << model::DescribeRuntime(a.runtime) << "\n";

  std::vector<demo::DemoResult> results;
  std::string text;
  for (const demo::DemoOptions& o : scenes) {
    std::optional<ProgressBar> bar;
    demo::DemoHooks hooks = demo::TextHooks(o, std::cout, std::cerr);
    hooks.reconstruct.ttt_progress = TuningProgress(&bar);
    hooks.reconstruct.inference_progress = [&](int, int) { EndBar(&bar); };
    results.push_back(demo::RunDemo(net, o, hooks));
    text += demo::DescribeDemo(results.back());
  }
  std::cout << text;  // every scene's table together at the end
  if (scenes.size() > 1 && a.options.viewer) {
    const std::string index = demo::WriteDemoIndex(a.options.out_dir, scenes, results);
    if (!index.empty()) std::cout << "open " << index << " for both scenes\n";
  }
}

}  // namespace

void RegisterDemo(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  demo::DemoOptions& o = args->options;
  args->tune.options = o.tune;
  CLI::App* cmd = app.add_subcommand(
      "demo",
      "reconstruct two held-out synthetic scenes (in the training domain, and shifted) with the "
      "bundled model, without Test3R, with Test3R and with Test3R-S, and score all three");
  AddOptions(*cmd, demo::DemoOptionTable(&o));
  AddOptions(*cmd, {{"weights", &args->weights, "model directory or file"},
                    OptionSpec{"focal-range", &args->focal_range,
                               "MIN,MAX focal in image widths (default: the scene's preset)"}
                        .Count(2)
                        .Above(0, 10)});
  cmd->add_option("--scenes", args->scenes,
                  "both (in-domain: style mixed, focal 0.7-1.1, data seed 4243; shifted: style "
                  "pastel, focal 1.2-1.6, data seed 4242), in-domain or shifted")
      ->check(CLI::IsMember({"both", "in-domain", "shifted"}))
      ->capture_default_str();
  cmd->add_option("--scene-seed", args->scene_seed, "data seed of every chosen scene");
  cmd->add_option("--style", args->style,
                  "scene style of every chosen scene (mixed is the training style)");
  cmd->add_flag(
      "--no-viewer", [args](int64_t n) { args->options.viewer = n == 0; },
      "do not write the browser pages (index.html, viewer.html)");
  AddOptions(*cmd, ttt::TuneOptionTable(&args->tune), "ttt-");
  AddOptions(*cmd, model::RuntimeOptionTable(&args->runtime));
  cmd->callback([args] { RunDemo(*args); });
}

}  // namespace test3r::cli
