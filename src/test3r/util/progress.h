#pragma once

// What a long run shows while it works: a progress line on stderr, stopwatches, and the "time per
// stage" summary. Used by the CLI; the Python module reports through its own callbacks.

#include <chrono>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace test3r {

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

// Seconds from `start` to now.
inline double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Seconds since construction.
class Stopwatch {
 public:
  double Seconds() const;

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

// "time per stage:" then each stage, the total and the peak resident memory, one per line.
std::string FormatStages(const std::vector<std::pair<std::string, double>>& stages);

}  // namespace test3r
