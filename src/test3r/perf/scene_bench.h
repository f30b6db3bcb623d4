#pragma once

// Timings of a whole scene for `test3r bench-scene`: pairwise inference over the complete graph
// with the encoder cache against upstream's per-pair encoding (checking that both predict the
// same), and global-alignment iterations per second on synthetic predictions.

#include <c10/core/Device.h>

#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "test3r/model/dust3r.h"
#include "test3r/model/runtime.h"
#include "test3r/recon/inference.h"
#include "test3r/util/options.h"

namespace test3r::perf {

struct SceneInferenceRow {
  int images = 0, pairs = 0;
  recon::InferenceStats cached, naive;
  double cached_seconds = 0, naive_seconds = 0;
  double max_difference = 0;  // max |pts3d_j| difference between the two schedules
};

// n = min_images..max_images random H x W images (seed 0), complete graph, after one warm-up pair.
std::vector<SceneInferenceRow> TimeSceneInference(model::Dust3r& net, int64_t height, int64_t width,
                                                  int min_images, int max_images, int batch_size);

struct AlignmentRow {
  int images = 0;
  std::string graph;
  int edges = 0;
  double init_seconds = 0;
  double iterations_per_second = 0;
  double peak_memory_mb = 0;  // resident, from the start of this configuration
};

// "N:GRAPH" (e.g. "8:complete") at H x W: MST init with OpenCV's PnP, then `iters` steps.
AlignmentRow TimeAlignment(const std::string& spec, int64_t height, int64_t width, int iters,
                           const c10::Device& device);

// The tables `test3r bench-scene` prints.
std::string FormatSceneInference(const std::vector<SceneInferenceRow>& rows);
std::string FormatAlignment(const std::vector<AlignmentRow>& rows);

// The largest n of a timed scene (images for inference, N of --ga N:GRAPH).
inline constexpr int kMaxBenchImages = 64;

struct SceneBenchOptions {
  int size = 0;  // the network input (model::ModelConfig::Input)
  int min_images = 2, max_images = 8;
  int batch_size = 8;
  int ga_iters = 20;
  std::vector<std::string> ga_configs = {"4:complete", "8:complete", "16:swin-4"};
  bool skip_inference = false, skip_ga = false;
};
// size, min-images, max-images, batch-size, ga-iters, ga, skip-inference, skip-ga.
OptionTable SceneBenchOptionTable(SceneBenchOptions* options);

// Both benchmarks, printed to `out` as each finishes (threads applied from `runtime` first);
// `make_model` runs only for the inference part. The alignment runs at 512x384.
void RunSceneBench(const SceneBenchOptions& options, const model::RuntimeOptions& runtime,
                   const std::function<model::Dust3r()>& make_model, std::ostream& out);

}  // namespace test3r::perf
