#pragma once

// What the CLI shows: progress bars on stderr, stage timings and result summaries on stdout.

#include <chrono>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "test3r/align/global_aligner.h"
#include "test3r/exporter/exporter.h"
#include "test3r/util/format.h"

namespace test3r::cli {

// One-line progress bar on stderr: "label [#####.....] 12/40 loss 0.0123"; logs (no terminal)
// get the final line only.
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

// Ends the bar's line, if one was drawn, so that the next output starts on its own line.
void EndBar(std::optional<ProgressBar>* bar);

// A progress callback that draws the alignment bar with the loss into *bar.
align::ProgressCallback AlignmentProgress(int niter, std::optional<ProgressBar>* bar);

// Seconds since construction.
class Stopwatch {
 public:
  double Seconds() const;

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

// "time per stage:" then each stage, the total and the peak resident memory.
void PrintStages(const std::vector<std::pair<std::string, double>>& stages);
// The alignment's outcome and the focals.
void PrintSceneResult(const align::Scene& scene, bool pair_viewer);
void PrintExport(const exporter::ExportSummary& s, const std::string& out);

}  // namespace test3r::cli
