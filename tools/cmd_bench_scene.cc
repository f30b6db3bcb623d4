// test3r bench-scene: (1) pairwise inference over the complete graph of n = 2..8 images with the
// encoder cache against upstream's per-pair encoding; (2) global-alignment iterations per second
// on synthetic predictions (n = 4 and 8 complete, 16 swin-4).

#include <iostream>
#include <memory>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/model/runtime.h"
#include "test3r/perf/scene_bench.h"

namespace test3r::cli {
namespace {

struct BenchSceneArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  int size = 0;
  int min_images = 2, max_images = 8;
  int batch_size = 8;
  int ga_iters = 20;
  std::vector<std::string> ga_configs = {"4:complete", "8:complete", "16:swin-4"};
  bool skip_inference = false, skip_ga = false;
};

void RunBenchScene(const BenchSceneArgs& a) {
  model::ApplyThreads(a.runtime);
  model::ResolveDtype(a.runtime);
  std::cout << "threads: " << at::get_num_threads() << "\n";
  if (!a.skip_inference) {
    model::Dust3r net = MakeModel(a.source, a.runtime);
    const model::InputSize input = net->config().Input(a.size);
    const int64_t w = input.size, h = input.LandscapeHeight();
    std::cout << "inference, complete graph, " << w << "x" << h << ", batch " << a.batch_size
              << ", " << a.runtime.dtype << " on " << a.runtime.device << "\n"
              << perf::FormatSceneInference(
                     perf::TimeSceneInference(net, h, w, a.min_images, a.max_images, a.batch_size));
  }
  if (a.skip_ga) return;
  const c10::Device device = model::ResolveDevice(a.runtime);
  const int w = 512, h = 384;
  std::cout << "global alignment, " << w << "x" << h << ", synthetic predictions, " << a.ga_iters
            << " iterations after the MST init, on " << a.runtime.device << "\n";
  std::vector<perf::AlignmentRow> rows;
  for (const std::string& spec : a.ga_configs)
    rows.push_back(perf::TimeAlignment(spec, h, w, a.ga_iters, device));
  std::cout << perf::FormatAlignment(rows);
}
}  // namespace

void RegisterBenchScene(CLI::App& app) {
  auto args = std::make_shared<BenchSceneArgs>();
  CLI::App* cmd = app.add_subcommand(
      "bench-scene",
      "encoder cache vs per-pair encoding for n = 2..8 images; global-alignment iterations/s");
  AddModelFlags(*cmd, &args->source);
  AddRuntimeFlags(*cmd, &args->runtime);
  AddSizeFlag(*cmd, &args->size);
  cmd->add_option("--min-images", args->min_images, "smallest n")->capture_default_str();
  cmd->add_option("--max-images", args->max_images, "largest n")->capture_default_str();
  cmd->add_option("--batch-size", args->batch_size, "pairs per decoder batch")
      ->capture_default_str();
  cmd->add_option("--ga-iters", args->ga_iters, "timed alignment iterations per configuration")
      ->capture_default_str();
  cmd->add_option("--ga", args->ga_configs, "alignment configurations N:GRAPH")
      ->capture_default_str();
  cmd->add_flag("--skip-inference", args->skip_inference, "alignment only (no network needed)");
  cmd->add_flag("--skip-ga", args->skip_ga, "inference only");
  MapOption(*cmd, "ga_iters", "--ga-iters");
  MapOption(*cmd, "ga", "--ga");
  MapOption(*cmd, "images", "--min-images/--max-images");
  MapOption(*cmd, "inference.batch_size", "--batch-size");
  cmd->callback([args] { RunBenchScene(*args); });
}

}  // namespace test3r::cli
