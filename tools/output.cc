#include "output.h"

#include <torch/torch.h>
#include <unistd.h>

#include <algorithm>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "test3r/util/format.h"
#include "test3r/util/memory.h"

namespace test3r::cli {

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

align::ProgressCallback AlignmentProgress(int niter, std::optional<ProgressBar>* bar) {
  return [niter, bar](int iteration, double loss) {
    if (!*bar) bar->emplace("alignment", niter);
    std::ostringstream s;
    s << "loss " << std::setprecision(6) << loss;
    (*bar)->Update(iteration + 1, s.str());
  };
}

double Stopwatch::Seconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void PrintStages(const std::vector<std::pair<std::string, double>>& stages) {
  double total = 0;
  std::cout << "time per stage:\n";
  for (const auto& [name, s] : stages) {
    std::cout << "  " << std::left << std::setw(14) << name << std::right << std::setw(10)
              << FormatSeconds(s) << "\n";
    total += s;
  }
  std::cout << "  " << std::left << std::setw(14) << "total" << std::right << std::setw(10)
            << FormatSeconds(total) << "\n"
            << "peak memory: " << std::fixed << std::setprecision(0) << PeakResidentMemoryMb()
            << " MB (max resident set)\n"
            << std::defaultfloat;
}

void PrintSceneResult(const align::Scene& scene, bool pair_viewer) {
  if (pair_viewer) {
    std::cout << "alignment: pair viewer (two images, no optimisation)\n";
  } else {
    std::cout << "alignment: " << scene.loss_curve.size() << " iterations, final loss "
              << std::setprecision(8) << scene.final_loss << "\n";
  }
  const at::Tensor f = scene.focals.detach().cpu().to(torch::kFloat64);
  std::cout << "focals (network pixels):";
  for (int64_t i = 0; i < f.size(0); ++i)
    std::cout << " " << std::fixed << std::setprecision(2) << f[i].item<double>();
  std::cout << std::defaultfloat << "\n";
  if (!torch::isfinite(scene.poses_c2w).all().item<bool>() ||
      !torch::isfinite(f).all().item<bool>())
    std::cerr << "warning: the alignment gave non-finite cameras (degenerate predictions, e.g. "
                 "points behind the cameras); the exports hold NaNs\n";
}

void PrintExport(const exporter::ExportSummary& s, const std::string& out) {
  std::cout << "wrote " << s.files.size() << " files to " << out << " (scene.npz, scene.ply "
            << s.points << " points, scene.glb, cameras.json, sparse/0 with " << s.colmap_points
            << " points, depth/, conf/, preview/";
  const bool page = std::find(s.files.begin(), s.files.end(), "viewer.html") != s.files.end();
  std::cout << (page ? ", viewer.html" : "") << ")\n";
  if (page) std::cout << "open " << out << "/viewer.html in a browser to see the reconstruction\n";
}

}  // namespace test3r::cli
