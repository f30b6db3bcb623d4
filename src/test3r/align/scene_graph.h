#pragma once

#include <string>
#include <utility>
#include <vector>

namespace test3r::align {

using Edge = std::pair<int, int>;  // (i, j): view1 = image i, view2 = image j

// The image pairs DUSt3R runs the network on (dust3r/image_pairs.py make_pairs), in upstream's
// order, for `num_images` images:
//   "complete"                 all (i, j) with j < i, i ascending then j ascending;
//   "swin[-K][-noncyclic]"     sliding window of K (default 3) neighbours, cyclic unless noncyclic;
//   "logwin[-K][-noncyclic]"   neighbours at offsets +-2^k, k < K (default 3);
//   "oneref[-I]"               (I, j) for every j != I (default I = 0).
// swin/logwin collect the pairs in a Python set and iterate it, so their order is CPython's set
// iteration order: it is reproduced exactly (CPython 3.11 tuple hash and set probing).
// symmetrize appends every (j, i) after the list. prefilter "seqN" / "cycN" then keeps the edges
// with |i - j| <= N (cyclic distance for cyc). An unknown graph name is an Error.
// Images of one scene: a complete graph of this many has ~1M pairs, whose predictions would not fit
// in memory anyway.
inline constexpr int kMaxSceneImages = 1000;

std::vector<Edge> MakePairs(int num_images, const std::string& scene_graph = "complete",
                            bool symmetrize = true, const std::string& prefilter = "");

}  // namespace test3r::align
