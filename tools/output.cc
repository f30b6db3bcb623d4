#include "output.h"

#include <iomanip>
#include <sstream>

namespace test3r::cli {

align::ProgressCallback AlignmentProgress(int niter, std::optional<ProgressBar>* bar) {
  return [niter, bar](int iteration, double loss) {
    if (!*bar) bar->emplace("alignment", niter);
    std::ostringstream s;
    s << "loss " << std::setprecision(6) << loss;
    (*bar)->Update(iteration + 1, s.str());
  };
}

ttt::TuneProgress TuningProgress(std::optional<ProgressBar>* bar, const std::string& label) {
  return [bar, label](int done, int total, double loss) {
    if (!*bar) bar->emplace(label.empty() ? "test-time training" : label, total);
    std::ostringstream s;
    s << "loss " << std::setprecision(4) << loss;
    (*bar)->Update(done, s.str());
  };
}

}  // namespace test3r::cli
