#pragma once

// Timings of a whole scene for `test3r bench-scene`: pairwise inference over the complete graph
// with the encoder cache against upstream's per-pair encoding (checking that both predict the
// same), and global-alignment iterations per second on synthetic predictions.

#include <c10/core/Device.h>

#include <string>
#include <vector>

#include "test3r/model/dust3r.h"
#include "test3r/recon/inference.h"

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

}  // namespace test3r::perf
