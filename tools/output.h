#pragma once

// Progress callbacks that draw the library's progress bars.

#include <optional>
#include <string>

#include "test3r/align/global_aligner.h"
#include "test3r/ttt/tuner.h"
#include "test3r/util/progress.h"

namespace test3r::cli {

// Draws "alignment [###...] 12/300 loss 0.0123" into *bar.
align::ProgressCallback AlignmentProgress(int niter, std::optional<ProgressBar>* bar);
// Draws "test-time training [###...] 3/12 loss 0.0123" into *bar.
ttt::TuneProgress TuningProgress(std::optional<ProgressBar>* bar, const std::string& label = "");

}  // namespace test3r::cli
