#include "test3r/ttt/triplets.h"

#include <algorithm>
#include <random>

#include "test3r/util/error.h"

namespace test3r::ttt {
namespace {

std::vector<Triplet> GraphTriplets(int n, const TripletOptions& o) {
  if (static_cast<int>(o.neighbours.size()) != n)
    Fail("triplets: the scene graph has ", o.neighbours.size(), " images, the scene ", n);
  if (o.per_image < 1) FailOption("ttt.per_image", o.per_image, "must be >= 1");
  std::mt19937_64 rng(o.seed);
  std::vector<std::vector<Triplet>> candidates(n);
  size_t available = 0;
  for (int r = 0; r < n; ++r) {
    for (int a : o.neighbours[r]) {
      for (int b : o.neighbours[r]) {
        if (a < 0 || b < 0 || a >= n || b >= n)
          Fail("triplets: neighbour ", a < 0 || a >= n ? a : b, " of image ", r, " outside ", n,
               " images");
        if (a != b && a != r && b != r) candidates[r].push_back({r, a, b});
      }
    }
    std::shuffle(candidates[r].begin(), candidates[r].end(), rng);
    available += candidates[r].size();
  }
  if (available == 0) Fail("triplets: no image of the scene graph has two neighbours");
  const size_t budget = std::min({available, static_cast<size_t>(o.max_triplets),
                                  static_cast<size_t>(o.per_image) * static_cast<size_t>(n)});
  std::vector<Triplet> out;
  for (size_t round = 0; out.size() < budget; ++round)
    for (int r = 0; r < n && out.size() < budget; ++r)
      if (round < candidates[r].size()) out.push_back(candidates[r][round]);
  return out;
}

}  // namespace

std::vector<Triplet> MakeTriplets(int n, const TripletOptions& o) {
  if (n < 1) Fail("test-time training needs at least one image, got ", n);
  if (o.max_triplets < 1) FailOption("ttt.max_triplets", o.max_triplets, "must be >= 1");
  if (!o.neighbours.empty()) return GraphTriplets(n, o);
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
