#include "test3r/util/progress.h"

#include <unistd.h>

#include <iomanip>
#include <iostream>
#include <sstream>

#include "test3r/util/format.h"
#include "test3r/util/memory.h"

namespace test3r {

ProgressBar::ProgressBar(std::string label, int total)
    : label_(std::move(label)), total_(total), tty_(::isatty(STDERR_FILENO)) {}

void ProgressBar::Update(int done, const std::string& suffix) {
  if (!tty_ && done != total_) return;
  const int width = 30;
  const int filled = total_ > 0 ? width * done / total_ : width;
  std::ostringstream line;
  line << "\r" << label_ << " [" << std::string(filled, '#') << std::string(width - filled, '.')
       << "] " << done << "/" << total_;
  if (!suffix.empty()) line << " " << suffix;
  std::cerr << line.str() << "\033[K" << std::flush;
}

void ProgressBar::Finish(const std::string& suffix) {
  Update(total_, suffix);
  std::cerr << "\n";
}

void EndBar(std::optional<ProgressBar>* bar) {
  if (*bar) std::cerr << "\n";
  bar->reset();
}

double Stopwatch::Seconds() const { return SecondsSince(start_); }

std::string FormatStages(const std::vector<std::pair<std::string, double>>& stages) {
  std::ostringstream out;
  double total = 0;
  out << "time per stage:\n";
  for (const auto& [name, s] : stages) {
    out << "  " << std::left << std::setw(14) << name << std::right << std::setw(10)
        << FormatSeconds(s) << "\n";
    total += s;
  }
  out << "  " << std::left << std::setw(14) << "total" << std::right << std::setw(10)
      << FormatSeconds(total) << "\n"
      << "peak memory: " << std::fixed << std::setprecision(0) << PeakResidentMemoryMb()
      << " MB (max resident set)\n";
  return out.str();
}

}  // namespace test3r
