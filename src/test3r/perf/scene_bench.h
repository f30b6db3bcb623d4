#pragma once

// Timings of a whole scene for `test3r bench-scene`: pairwise inference over the complete graph
// with the encoder cache against upstream's per-pair encoding (checking that both predict the
// same), and global-alignment iterations per second on synthetic predictions.

#include <c10/core/Device.h>

#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "test3r/align/pair_predictions.h"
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
  std::string graph;  // as asked ("auto" resolved in `resolved`)
  std::string resolved;
  int edges = 0;
  double init_seconds = 0;
  double iterations_per_second = 0;
  double peak_memory_mb = 0;   // resident, from the start of this configuration
  double start_memory_mb = 0;  // resident when it started (the process before the scene)
  double store_mb = 0;         // the pair predictions (PairPredictions::Bytes)
};

// "N:GRAPH" (e.g. "8:complete", "64:auto") at H x W: MST init with OpenCV's PnP, then `iters`
// steps, on synthetic predictions held in `storage`. Retrieval graphs take the similarity of the
// synthetic cameras (minus the distance of their centres), standing in for the encoder's.
AlignmentRow TimeAlignment(const std::string& spec, int64_t height, int64_t width, int iters,
                           const c10::Device& device,
                           align::PairStorage storage = align::PairStorage::kFloat32);

// Camera errors of a reconstructed sequence against its ground truth (both cam-to-world [n, 4, 4],
// OpenCV axes): the relative rotation error of every pair of views (the angle of
// R_est_i^T R_est_j against R_gt_i^T R_gt_j, blind to the gauge), and per view the centre error
// after the similarity that best maps the estimated camera centres onto the true ones (Umeyama; in
// units of the true trajectory's extent) and the rotation error after the one rotation that best
// maps the estimated rotations onto the true ones.
struct PoseErrors {
  double median_relative_rotation_deg = 0;
  double max_relative_rotation_deg = 0;
  double median_centre_error = 0;  // fraction of the true camera centres' extent
  double max_centre_error = 0;
  std::vector<double> frame_rotation_deg, frame_centre_error;
};
PoseErrors ComparePoses(const at::Tensor& estimated, const at::Tensor& truth);

// One point of the cost curve: `test3r reconstruct`'s path (recon::Reconstruct, images loaded
// from files) on a synthetic sequence of `images` views with exact poses (synth::RenderScene,
// one arc around a room, at the model's input size).
struct CurveRow {
  int images = 0;
  std::string graph;  // as resolved
  int pairs = 0;
  int triplets = 0;  // Test3R's triplets for this graph (tuned on only with ttt)
  bool ttt = false;
  double inference_seconds = 0, ttt_seconds = 0, alignment_seconds = 0;
  double peak_memory_mb = 0;  // resident, from the start of this point
  double store_mb = 0;        // the pair predictions
  PoseErrors errors;
};

// The tables `test3r bench-scene` prints.
std::string FormatSceneInference(const std::vector<SceneInferenceRow>& rows);
std::string FormatAlignment(const std::vector<AlignmentRow>& rows);
std::string FormatCurveHeader();
std::string FormatCurveRow(const CurveRow& row);

// The largest n of a timed scene (images for inference, N of --ga N:GRAPH).
inline constexpr int kMaxBenchImages = 64;

struct SceneBenchOptions {
  int size = 0;  // the network input (model::ModelConfig::Input)
  int min_images = 2, max_images = 8;
  int batch_size = 8;
  int ga_iters = 20;
  std::vector<std::string> ga_configs = {"4:complete", "8:complete", "16:swin-4"};
  bool skip_inference = false, skip_ga = false;
  // How the pair predictions are held (align::ParsePairStorage): the --ga scenes and the curve.
  std::string pair_storage = "compact";
  // The cost curve: numbers of views (empty: none), the scene graph, Test3R on or off, the
  // alignment's iterations, and a CSV file for the per-view errors ("" = none).
  std::vector<std::string> curve;
  std::string curve_graph = "auto";
  bool curve_ttt = false;
  int curve_niter = 300;
  std::string curve_csv;
};
// size, min-images, max-images, batch-size, ga-iters, ga, skip-inference, skip-ga, pair-storage,
// curve, curve-graph, curve-ttt, curve-niter, curve-csv.
OptionTable SceneBenchOptionTable(SceneBenchOptions* options);

// One point of the curve with options' size, graph, storage, batch, Test3R and iterations.
CurveRow TimeReconstruction(model::Dust3r& net, int images, const SceneBenchOptions& options);

// The benchmarks, printed to `out` as each finishes (threads applied from `runtime` first), after
// the CPU model and its sgemm rate; `make_model` runs only for the inference part and the curve.
// The --ga alignment runs at 512x384, the curve (when given) last, at the model's input size.
void RunSceneBench(const SceneBenchOptions& options, const model::RuntimeOptions& runtime,
                   const std::function<model::Dust3r()>& make_model, std::ostream& out);

}  // namespace test3r::perf
