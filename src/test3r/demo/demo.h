#pragma once

// test3r demo: renders held-out synthetic scenes, one in the bundled model's training domain and
// one shifted (a style and focal range it never saw), reconstructs each with the model without
// Test3R, with Test3R (deep prompts) and with Test3R-S (shallow), scores every run against the
// ground truth and exports every reconstruction.

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "test3r/eval/metrics.h"
#include "test3r/model/dust3r.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/synth/synth.h"
#include "test3r/ttt/tuner.h"

namespace test3r::demo {

struct DemoOptions {
  std::string out_dir = "demo_out";
  std::string name = "shifted";  // the scene's name in the output and on the pages
  // The held-out shifted domain of docs/results.md.
  uint64_t scene_seed = 4242;
  std::string style = "pastel";
  bool viewer = true;  // each run's viewer.html and the comparison page index.html
  size_t viewer_points = 500000;
  int views = 5;
  double focal_min = 1.2, focal_max = 1.6;  // image widths
  // Test3R settings, chosen on the validation scenes of docs/results.md (not the test scenes).
  ttt::TuneOptions tune = DefaultTuning();
  static ttt::TuneOptions DefaultTuning();
};

// out, views, viewer-points (the scenes, focal range and Test3R by the caller).
OptionTable DemoOptionTable(DemoOptions* options);

// The demo's scenes, each held out: their data seeds are used by no training or evaluation set
// (training: data seeds 11 and 12; docs/results.md: 2, 3, 4001 and 5001; and a synthetic scene is
// a function of its data seed and index).
//   "in-domain": the training style (mixed) and focal range (0.7-1.1 image widths), data seed
//     4243: what the bundled model is competent on;
//   "shifted": style pastel, focal 1.2-1.6 (results.md's shifted domain), data seed 4242: where
//     Test3R's effect is the point.
// `which` is "both" (in-domain, then shifted), "in-domain" or "shifted"; each keeps `base`'s other
// options and writes under base.out_dir/<name with '_' for '-'>.
std::vector<DemoOptions> DemoScenes(const std::string& which, const DemoOptions& base);

struct DemoRun {
  std::string label;  // "DUSt3R", "DUSt3R + Test3R", "DUSt3R + Test3R-S"
  std::string dir;    // its exports, under out_dir
  std::optional<ttt::TuneOptions> tune;
  bool ok = false;
  std::string error;  // when !ok
  eval::ReconstructionMetrics metrics;
  // Each view's median-scaled depth against the ground truth.
  eval::ViewDepthMetrics depth;
  double seconds = 0;  // Test3R + inference + alignment
};

struct DemoResult {
  std::string name;  // the scene's, from DemoOptions
  synth::SynthOptions scene;
  // What a constant depth per view scores (the "no skill" reference; NaN until a run is scored).
  eval::ViewDepthMetrics constant_depth = eval::MeanViewDepth({});
  std::string scene_dir;
  std::vector<DemoRun> runs;
  std::string page;  // index.html: the runs side by side with the ground truth ("" if not written)
};

struct DemoHooks {
  std::function<void(const DemoResult& so_far)> scene_ready;  // after the scene is rendered
  std::function<void(const DemoRun& run)> run_started;
  std::function<void(const DemoRun& run, const recon::ReconstructResult& result)> run_finished;
  recon::ReconstructHooks reconstruct;
};

DemoResult RunDemo(model::Dust3r& net, const DemoOptions& options, const DemoHooks& hooks = {});

// Hooks that report the scene, each run's settings, tuning and outcome as lines on `out` (a run
// that cannot be scored on `err`); the reconstruct hooks are left empty.
DemoHooks TextHooks(const DemoOptions& options, std::ostream& out, std::ostream& err);
// The table, the metric legend and the page to open.
std::string DescribeDemo(const DemoResult& result);

// With several scenes: out_dir/index.html, a page that links each scene's comparison page with
// its table; returns its path ("" when no scene wrote a page).
std::string WriteDemoIndex(const std::string& out_dir, const std::vector<DemoOptions>& scenes,
                           const std::vector<DemoResult>& results);

// The metric table: one row per run (Acc, Acc-med, Comp, Comp-med, NC, NC-med, then depth AbsRel
// and delta < 1.25), then a "constant depth" row with the reference's depth metrics.
std::string FormatDemoTable(const DemoResult& result);

}  // namespace test3r::demo
