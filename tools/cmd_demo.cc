// test3r demo: the bundled model on a held-out synthetic scene, without and with Test3R.

#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>

#include "commands.h"
#include "output.h"
#include "runtime_flags.h"
#include "test3r/demo/demo.h"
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
  std::vector<double> focal_range;
  ttt::TuneRequest tune;
  model::RuntimeOptions runtime = model::RuntimeOptions::Fp32();
};

void RunDemo(DemoArgs& a) {
  if (!fs::exists(fs::path(a.weights) / "model.safetensors") && !fs::is_regular_file(a.weights))
    Fail("demo: no model at ", a.weights, " (the bundled models/test3r_small; or give --weights)");
  demo::DemoOptions& o = a.options;
  o.focal_min = a.focal_range[0];
  o.focal_max = a.focal_range[1];
  o.tune = a.tune.Resolve();
  model::Dust3r net = MakeModel({a.weights, "", 0, ""}, a.runtime);
  std::cout << "runtime: " << model::DescribeRuntime(a.runtime) << "\n";

  std::optional<ProgressBar> bar;
  demo::DemoHooks hooks = demo::TextHooks(o, std::cout, std::cerr);
  hooks.reconstruct.ttt_progress = TuningProgress(&bar);
  hooks.reconstruct.inference_progress = [&](int, int) { EndBar(&bar); };
  std::cout << demo::DescribeDemo(demo::RunDemo(net, o, hooks));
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
  AddOptions(*cmd, demo::DemoOptionTable(&o));
  AddOptions(*cmd, {{"weights", &args->weights, "model directory or file"},
                    OptionSpec{"focal-range", &args->focal_range, "MIN,MAX focal in image widths"}
                        .Count(2)
                        .Above(0, 10)});
  cmd->add_flag(
      "--no-viewer", [args](int64_t n) { args->options.viewer = n == 0; },
      "do not write the browser pages (index.html, viewer.html)");
  AddOptions(*cmd, ttt::TuneOptionTable(&args->tune), "ttt-");
  AddOptions(*cmd, model::RuntimeOptionTable(&args->runtime));
  cmd->callback([args] { RunDemo(*args); });
}

}  // namespace test3r::cli
