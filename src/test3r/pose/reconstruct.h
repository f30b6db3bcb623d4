#pragma once

#include "test3r/align/global_aligner.h"

namespace test3r::pose {

// The scene from the pair predictions the way upstream's demo builds it: a PairViewer when the
// pairs are exactly (0, 1) and (1, 0), otherwise the PointCloudOptimizer (GlobalAlign with
// options.init, "mst" by default). An unset options.pnp becomes OpenCvPnpSolver(), as upstream.
align::Scene ReconstructScene(const align::PairPredictions& pairs,
                              align::GlobalAlignOptions options,
                              const align::ProgressCallback& progress = {});

}  // namespace test3r::pose
