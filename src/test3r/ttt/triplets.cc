#include "test3r/ttt/triplets.h"

#include <algorithm>
#include <random>

#include "test3r/util/error.h"

namespace test3r::ttt {

std::vector<Triplet> MakeTriplets(int n, const TripletOptions& o) {
  if (n < 1) Fail("test-time training needs at least one image, got ", n);
  if (o.max_triplets < 1) FailOption("ttt.max_triplets", o.max_triplets, "must be >= 1");
  std::vector<Triplet> all;
  for (int r = 0; r < n; ++r) {
    for (int a = 0; a < n; ++a) {
      for (int b = 0; b < n; ++b) {
        if (o.distinct_sources && a == b) continue;
        all.push_back({r, a, b});
      }
    }
  }
  if (static_cast<int>(all.size()) > o.max_triplets) {
    std::mt19937_64 rng(o.seed);
    std::shuffle(all.begin(), all.end(), rng);
    all.resize(o.max_triplets);
  }
  return all;
}

void ShuffleTriplets(std::vector<Triplet>* triplets, uint64_t seed, int epoch) {
  std::mt19937_64 rng(seed * 1000003ull + static_cast<uint64_t>(epoch) + 1);
  std::shuffle(triplets->begin(), triplets->end(), rng);
}

}  // namespace test3r::ttt
