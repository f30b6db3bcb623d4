#pragma once

#include <cstdint>
#include <vector>

namespace test3r::ttt {

// (ref, src1, src2): the two pointmaps of ref, predicted with src1 and with src2, should agree.
struct Triplet {
  int ref = 0, src1 = 0, src2 = 0;
};

struct TripletOptions {
  int max_triplets = 165;         // the paper's cap; a random subset is drawn once above it
  bool distinct_sources = false;  // drop src1 == src2 (their loss is zero by construction)
  uint64_t seed = 0;
  // The scene graph's adjacency (align::Neighbours): when set, triplets come from the graph, both
  // sources adjacent to ref, about per_image of them per image (a budget linear in the number of
  // images), max_triplets still the hard cap. Empty: the paper's rule.
  std::vector<std::vector<int>> neighbours;
  int per_image = 4;
};

// The paper's rule (no neighbours): all ordered triplets of n images (n^3, src1 == src2 and ref
// among the sources included, as the official code enumerates them), capped by a seeded random
// subset of max_triplets.
// The graph's rule: the candidates of each ref are the ordered pairs of distinct images adjacent
// to it (src1 != src2, neither is ref); refs take turns (ref 0, 1, ..., each drawing its next
// candidate from a seeded shuffle of its own) until min(max_triplets, per_image * n) triplets,
// so that every image serves as reference about equally often. An image with fewer than two
// neighbours is no reference.
std::vector<Triplet> MakeTriplets(int num_images, const TripletOptions& options);

// The per-epoch reshuffle (deterministic for a given seed and epoch).
void ShuffleTriplets(std::vector<Triplet>* triplets, uint64_t seed, int epoch);

}  // namespace test3r::ttt
