// test3r bench-scene: (1) pairwise inference over the complete graph of n = 2..8 images with the
// encoder cache against upstream's per-pair encoding; (2) global-alignment iterations per second
// on synthetic predictions (n = 4 and 8 complete, 16 swin-4; compact or float32 pair store);
// (3) with --curve N..., the cost curve: reconstructions of synthetic sequences of N views with
// exact poses (pairs, triplets, stage times, peak memory, camera errors; docs/scale.md).

#include <iostream>
#include <memory>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/perf/scene_bench.h"

namespace test3r::cli {

void RegisterBenchScene(CLI::App& app) {
  struct Args {
    ModelSource source;
    model::RuntimeOptions runtime;
    perf::SceneBenchOptions options;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "bench-scene",
      "encoder cache vs per-pair encoding for n = 2..8 images; global-alignment iterations/s; "
      "with --curve, reconstruction cost and camera errors against the number of views");
  AddModelFlags(*cmd, &args->source, &args->runtime);
  AddOptions(*cmd, perf::SceneBenchOptionTable(&args->options));
  MapOption(*cmd, "images", "--min-images/--max-images");
  cmd->callback([args] {
    perf::RunSceneBench(
        args->options, args->runtime, [&] { return MakeModel(args->source, args->runtime); },
        std::cout);
  });
}

}  // namespace test3r::cli
