#pragma once

// What the network predicts for a scene's pairs, in the form the alignment consumes: the
// interface between recon (which runs the network) and align (which does not know it).

#include <ATen/core/Tensor.h>

#include <string>
#include <vector>

#include "test3r/align/scene_graph.h"

namespace test3r::align {

// How the predictions are held in memory. float32: as the network returns them, 16 bytes per pixel
// and side (points 12, confidence 4). compact: points in float16, clamped to +-65504 (the largest
// finite half; points that far out are outliers), confidences in bfloat16 (its range is
// float32's): 8 bytes per pixel and side. The global aligner and its MST init work from either
// (compact values are converted per edge, or per chunk of pixels inside the loss).
enum class PairStorage { kFloat32, kCompact };
// "float32" or "compact"; anything else is an Error.
PairStorage ParsePairStorage(const std::string& name);
const char* ToString(PairStorage storage);
at::Tensor CompactPoints(const at::Tensor& pts3d);     // float16, clamped to +-65504
at::Tensor CompactConfidence(const at::Tensor& conf);  // bfloat16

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

  // Converts every tensor to `storage` in place, one at a time (each old tensor is released as it
  // is replaced, unless it shares its storage with others, e.g. slices of one decoder batch).
  void Store(PairStorage storage);
  // numel x element size summed over the prediction tensors.
  int64_t Bytes() const;
};

}  // namespace test3r::align
