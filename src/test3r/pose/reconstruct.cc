#include "test3r/pose/reconstruct.h"

#include <torch/torch.h>

#include "test3r/pose/pair_viewer.h"
#include "test3r/pose/pnp.h"

namespace test3r::pose {

align::Scene ReconstructScene(const align::PairPredictions& pairs,
                              align::GlobalAlignOptions options,
                              const align::ProgressCallback& progress) {
  const bool is_pair =
      pairs.edges.size() == 2 &&
      ((pairs.edges[0] == align::Edge{0, 1} && pairs.edges[1] == align::Edge{1, 0}) ||
       (pairs.edges[0] == align::Edge{1, 0} && pairs.edges[1] == align::Edge{0, 1}));
  if (is_pair) {
    PairViewerOptions viewer;
    viewer.min_conf_thr = options.min_conf_thr;
    return PairViewer(pairs, viewer).scene;
  }
  if (!options.pnp) options.pnp = OpenCvPnpSolver();
  return align::GlobalAlign(pairs, options, progress);
}

}  // namespace test3r::pose
