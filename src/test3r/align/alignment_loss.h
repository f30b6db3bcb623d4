#pragma once

// The pairwise term of global alignment in one pass over the data, with its gradient: for every
// edge e = (i, j) and pixel a, the distance between world point X[i, a] (X[j, a]) and the edge's
// prediction pred_i[e, a] (pred_j[e, a]) moved by the edge's similarity (R_e, t_e), weighted by
// confidence. Autograd through the same expression builds about ten [E, A, 3] temporaries per
// iteration; this kernel reads each prediction once and writes only the gradients.

#include <ATen/core/Tensor.h>

namespace test3r::align {

struct PairwiseTerm {
  at::Tensor pred_i, pred_j;      // [E, A, 3] float32, constant
  at::Tensor weight_i, weight_j;  // [E, A] float32, constant
  at::Tensor ei, ej;              // [E] int64 image of each side
  double area_i = 1, area_j = 1;  // normalisers of the two sums
  bool l1 = true;                 // Euclidean distance (l1) or its square (l2)
};

// Whether the fused kernel serves these tensors (float32 CPU); otherwise use autograd ops.
bool FusedPairwiseLossAvailable(const at::Tensor& world);

// sum_e,a w_i |X[ei_e, a] - (R_e pred_i + t_e)| / area_i + the same for j, differentiable in
// world [n, A, 3], rot [E, 3, 3] (scaled rotation) and trans [E, 3].
at::Tensor FusedPairwiseLoss(const at::Tensor& world, const at::Tensor& rot,
                             const at::Tensor& trans, const PairwiseTerm& term);

}  // namespace test3r::align
