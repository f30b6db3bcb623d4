#pragma once

// Shared pieces of the test3r CLI: runtime flags, model construction from flags, stage timing,
// a terminal progress bar. No algorithms here.

#include <CLI/CLI.hpp>
#include <chrono>
#include <string>
#include <utility>
#include <vector>

#include "test3r/model/dust3r.h"
#include "test3r/model/runtime.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/ttt/tuner.h"

namespace test3r::cli {

// --device, --dtype, --threads
void AddRuntimeFlags(CLI::App& app, model::RuntimeOptions* options);

// --weights PATH | --random-init CONFIG.json (exactly one)
struct ModelSource {
  std::string weights;
  std::string random_init;
  uint64_t seed = 0;
};
void AddModelFlags(CLI::App& app, ModelSource* source, bool allow_random = true);
model::Dust3r MakeModel(const ModelSource& source);

// The Test3R options shared by tune, reconstruct and eval (defaults: ttt::TuneOptions).
struct TuneFlags {
  ttt::TuneOptions options;
  bool shallow = false;
  std::string order = "paper";
};
// prefix goes in front of the names that other commands also use (lr, epochs, accum, seed):
// reconstruct and eval register --ttt-lr etc. next to the alignment's --lr.
void AddTuneFlags(CLI::App& app, TuneFlags* flags, const std::string& prefix = "");
ttt::TuneOptions ResolveTuneFlags(const TuneFlags& flags);
// Tunes with a progress bar and prints the per-epoch and before/after summary.
ttt::TuneResult RunTuning(model::Dust3r& net, const std::vector<at::Tensor>& images,
                          const ttt::TuneOptions& o);

// A before_inference hook of recon::ReconstructImages that runs RunTuning on the scene's images;
// the tuning result goes to *result when given.
decltype(recon::ReconstructHooks::before_inference) TuningHook(const ttt::TuneOptions& options,
                                                               ttt::TuneResult* result = nullptr);

// --load-prompts FILE: sets the model's prompts from a file written by tune / reconstruct.
void LoadPromptsInto(model::Dust3r& net, const std::string& path);

// Records named stage durations and prints them as a table.
class StageTimer {
 public:
  void Start(const std::string& stage);
  void Stop();
  double Seconds(const std::string& stage) const;
  void Print() const;

 private:
  std::vector<std::pair<std::string, double>> stages_;
  std::string current_;
  std::chrono::steady_clock::time_point start_;
};

// One-line progress bar on stderr: "label [#####.....] 12/40 loss 0.0123".
class ProgressBar {
 public:
  ProgressBar(std::string label, int total);
  void Update(int done, const std::string& suffix = "");
  void Finish(const std::string& suffix = "");

 private:
  std::string label_;
  int total_;
  bool tty_;
};

std::string FormatSeconds(double s);

}  // namespace test3r::cli
