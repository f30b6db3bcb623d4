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
};

// All ordered triplets of n images (n^3, as in the paper), capped by a seeded random subset.
std::vector<Triplet> MakeTriplets(int num_images, const TripletOptions& options);

// The per-epoch reshuffle (deterministic for a given seed and epoch).
void ShuffleTriplets(std::vector<Triplet>* triplets, uint64_t seed, int epoch);

}  // namespace test3r::ttt
