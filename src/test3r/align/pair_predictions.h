#pragma once

// What the network predicts for a scene's pairs, in the form the alignment consumes: the
// interface between recon (which runs the network) and align (which does not know it).

#include <ATen/core/Tensor.h>

#include <vector>

#include "test3r/align/scene_graph.h"

namespace test3r::align {

// The network output for E ordered pairs (upstream's inference() dict, one entry per edge).
struct PairPredictions {
  std::vector<Edge> edges;          // (i, j)
  std::vector<at::Tensor> pts3d_i;  // [H_i, W_i, 3]: view i in camera i's frame
  std::vector<at::Tensor> conf_i;   // [H_i, W_i]
  std::vector<at::Tensor> pts3d_j;  // [H_j, W_j, 3]: view j in camera i's frame
  std::vector<at::Tensor> conf_j;   // [H_j, W_j]

  // From batched tensors (all images of one size): edges [E, 2] (any dtype), pts [E, H, W, 3],
  // conf [E, H, W].
  static PairPredictions FromStacked(const at::Tensor& edges, const at::Tensor& pts3d_i,
                                     const at::Tensor& conf_i, const at::Tensor& pts3d_j,
                                     const at::Tensor& conf_j);
};

}  // namespace test3r::align
