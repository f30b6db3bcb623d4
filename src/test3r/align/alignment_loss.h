#pragma once

// The pairwise term of global alignment in one pass over the data, with its gradient: for every
// edge e = (i, j) and pixel a, the distance between world point X[i, a] (X[j, a]) and the edge's
// prediction pred_i[e, a] (pred_j[e, a]) moved by the edge's similarity (R_e, t_e), weighted by
// confidence. Autograd through the same expression builds about ten [E, A, 3] temporaries per
// iteration; this kernel reads each prediction once and writes only the gradients.

#include <ATen/core/Tensor.h>

#include <vector>

namespace test3r::align {

// Per edge e, pred [a_e, 3] (any shape of a_e x 3 values) and weight [a_e], contiguous on the
// CPU, float32 or float16 (the compact store, align::PairStorage; converted to float32 a chunk of
// pixels at a time), a_e <= A: pixels a_e..A of the edge count as weight 0. Constant.
struct PairwiseTerm {
  std::vector<at::Tensor> pred_i, pred_j;
  std::vector<at::Tensor> weight_i, weight_j;
  at::Tensor ei, ej;              // [E] int64 image of each side
  double area_i = 1, area_j = 1;  // normalisers of the two sums
  bool l1 = true;                 // Euclidean distance (l1) or its square (l2)
};

// Whether the fused kernel serves these tensors (float32 CPU world points); otherwise use autograd
// ops.
bool FusedPairwiseLossAvailable(const at::Tensor& world);

// sum_e,a w_i |X[ei_e, a] - (R_e pred_i + t_e)| / area_i + the same for j, differentiable in
// world [n, A, 3], rot [E, 3, 3] (scaled rotation) and trans [E, 3].
at::Tensor FusedPairwiseLoss(const at::Tensor& world, const at::Tensor& rot,
                             const at::Tensor& trans, const PairwiseTerm& term);

}  // namespace test3r::align
