#include "test3r/align/scene_graph.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <set>
#include <sstream>

#include "test3r/util/error.h"

namespace test3r::align {
namespace {

using Edges = std::vector<Edge>;

// "1,0 2,0" -> {{1, 0}, {2, 0}}
Edges Parse(const std::string& text) {
  Edges out;
  std::istringstream in(text);
  std::string token;
  while (in >> token) {
    const size_t comma = token.find(',');
    out.emplace_back(std::stoi(token.substr(0, comma)), std::stoi(token.substr(comma + 1)));
  }
  return out;
}

// Expected lists follow dust3r/image_pairs.py make_pairs line by line. For swin/logwin the pairs
// go through a Python set, so their order is CPython 3.11's iteration order of that set (worked
// out with the same loops over integer ids in CPython 3.11, the generator's version).

TEST(MakePairs, CompleteIsLowerTriangleThenSwapped) {
  EXPECT_EQ(MakePairs(4, "complete", false), Parse("1,0 2,0 2,1 3,0 3,1 3,2"));
  EXPECT_EQ(MakePairs(3, "complete", true), Parse("1,0 2,0 2,1 0,1 0,2 1,2"));
  // The order of the ga_synthetic fixture (input.edges).
  EXPECT_EQ(MakePairs(4), Parse("1,0 2,0 2,1 3,0 3,1 3,2 0,1 0,2 1,2 0,3 1,3 2,3"));
  EXPECT_EQ(MakePairs(2), Parse("1,0 0,1"));
}

TEST(MakePairs, OneRef) {
  EXPECT_EQ(MakePairs(4, "oneref", false), Parse("0,1 0,2 0,3"));
  EXPECT_EQ(MakePairs(4, "oneref-2", true), Parse("2,0 2,1 2,3 0,2 1,2 3,2"));
  EXPECT_THROW(MakePairs(4, "oneref-7"), Error);
}

TEST(MakePairs, SlidingWindowFollowsPythonSetOrder) {
  EXPECT_EQ(MakePairs(5, "swin", false), Parse("0,1 2,4 1,2 0,4 3,4 0,3 1,4 2,3 0,2 1,3"));
  EXPECT_EQ(MakePairs(8, "swin", false), Parse("3,4 4,6 5,7 0,2 0,5 1,6 2,5 1,3 4,5 5,6 3,6 0,1 "
                                               "0,7 2,4 1,2 2,7 6,7 4,7 3,5 0,3 1,4 0,6 2,3 1,7"));
  EXPECT_EQ(MakePairs(8, "swin-noncyclic", false),
            Parse("0,1 2,4 1,2 3,4 0,3 4,6 1,4 5,7 2,3 6,7 0,2 4,5 5,6 3,6 2,5 1,3 4,7 3,5"));
  EXPECT_EQ(MakePairs(6, "swin-2", false),
            Parse("0,1 2,4 1,2 0,4 3,4 1,5 2,3 0,2 4,5 0,5 1,3 3,5"));
  // A window wider than the sequence wraps onto the image itself, as upstream does.
  EXPECT_EQ(MakePairs(4, "swin-5", false), Parse("0,1 1,2 0,0 1,1 0,3 2,3 0,2 3,3 2,2 1,3"));
  const Edges sym = MakePairs(5, "swin", true);
  ASSERT_EQ(sym.size(), 20u);
  EXPECT_EQ(sym[10], (Edge{1, 0}));
  EXPECT_EQ(sym[11], (Edge{4, 2}));
}

TEST(MakePairs, LogWindowFollowsPythonSetOrder) {
  EXPECT_EQ(
      MakePairs(8, "logwin", false),
      Parse("3,4 3,7 4,6 5,7 0,2 1,3 4,5 5,6 0,1 0,7 2,4 1,2 0,4 1,5 6,7 3,5 0,6 2,3 1,7 2,6"));
  EXPECT_EQ(MakePairs(8, "logwin-noncyclic", false),
            Parse("0,1 2,4 1,2 0,4 3,4 1,5 3,7 4,6 5,7 2,3 6,7 0,2 4,5 2,6 5,6 1,3 3,5"));
  // 24 pairs: the set grows past 32 slots, so this also covers CPython's resize.
  EXPECT_EQ(MakePairs(12, "logwin-2", false),
            Parse("3,4 4,6 5,7 0,2 8,9 9,11 1,3 0,11 6,8 4,5 5,6 0,1 "
                  "9,10 2,4 1,2 10,11 0,10 1,11 7,9 6,7 3,5 8,10 2,3 7,8"));
}

TEST(MakePairs, PrefilterAndErrors) {
  EXPECT_EQ(MakePairs(4, "complete", false, "seq1"), Parse("1,0 2,1 3,2"));
  EXPECT_EQ(MakePairs(4, "complete", false, "cyc1"), Parse("1,0 2,1 3,0 3,2"));
  EXPECT_THROW(MakePairs(4, "ring"), Error);
  EXPECT_THROW(MakePairs(1), Error);
  EXPECT_THROW(MakePairs(4, "complete", true, "foo"), Error);
}

// Images on a line: similarity falls with the distance along it, so nearest neighbours are the
// sequence neighbours; `shuffle` relabels them so that file order says nothing.
ImageSimilarity LineSimilarity(int n, const std::vector<int>& position) {
  ImageSimilarity s{n, std::vector<float>(static_cast<size_t>(n) * n)};
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      s.values[static_cast<size_t>(i) * n + j] =
          1.0f / (1.0f + std::abs(position[i] - position[j]));
  return s;
}

TEST(MakePairs, RetrievalFindsTheNearestImagesInAnyOrder) {
  const int n = 12;
  std::vector<int> position(n);
  for (int i = 0; i < n; ++i) position[i] = (i * 5) % n;  // a permutation (5 and 12 coprime)
  const ImageSimilarity sim = LineSimilarity(n, position);
  const Edges pairs = MakePairs(n, "retrieval-2", false, "", &sim);
  // Every image is paired with both of its neighbours along the line, wherever it is in the list.
  const auto adjacent = Neighbours(n, pairs);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const bool near = std::abs(position[i] - position[j]) == 1;
      const bool paired = std::find(adjacent[i].begin(), adjacent[i].end(), j) != adjacent[i].end();
      if (near) {
        EXPECT_TRUE(paired) << i << " " << j;
      }
    }
  }
  EXPECT_TRUE(IsConnected(n, pairs));
  EXPECT_LE(pairs.size(), static_cast<size_t>(n * 2));  // O(N K), each pair once
  // Deterministic, and symmetrisation appends the swapped pairs.
  EXPECT_EQ(MakePairs(n, "retrieval-2", false, "", &sim), pairs);
  const Edges sym = MakePairs(n, "retrieval-2", true, "", &sim);
  ASSERT_EQ(sym.size(), 2 * pairs.size());
  EXPECT_EQ(sym[pairs.size()], Edge(pairs[0].second, pairs[0].first));
}

TEST(MakePairs, RetrievalIsConnectedWhenNeighboursFormIslands) {
  // Two tight clusters far apart: the 2 nearest neighbours stay inside each cluster, the spanning
  // tree adds the one bridge.
  const int n = 10;
  std::vector<int> position(n);
  for (int i = 0; i < n; ++i) position[i] = i < 5 ? i : 1000 + i;
  const ImageSimilarity sim = LineSimilarity(n, position);
  const Edges pairs = MakePairs(n, "retrieval-2", false, "", &sim);
  EXPECT_TRUE(IsConnected(n, pairs));
  int bridges = 0;
  for (const Edge& e : pairs) bridges += (e.first < 5) != (e.second < 5);
  EXPECT_EQ(bridges, 1);
}

TEST(MakePairs, UnionsAutoAndErrors) {
  const int n = 40;
  std::vector<int> position(n);
  for (int i = 0; i < n; ++i) position[i] = i;
  const ImageSimilarity sim = LineSimilarity(n, position);
  EXPECT_EQ(ResolveSceneGraph("auto", kAutoCompleteMaxImages), "complete");
  EXPECT_EQ(ResolveSceneGraph("auto", kAutoCompleteMaxImages + 1), kAutoSparseGraph);
  EXPECT_EQ(ResolveSceneGraph("swin-3", 100), "swin-3");
  EXPECT_EQ(MakePairs(8, "auto"), MakePairs(8, "complete"));
  EXPECT_TRUE(NeedsSimilarity(ResolveSceneGraph("auto", n)));
  EXPECT_FALSE(NeedsSimilarity("swin-2+logwin-3"));
  // A union keeps each unordered pair once, the first graph's pairs first.
  const Edges swin = MakePairs(n, "swin-2-noncyclic", false);
  const Edges both = MakePairs(n, "swin-2-noncyclic+retrieval-4", false, "", &sim);
  ASSERT_GE(both.size(), swin.size());
  EXPECT_TRUE(std::equal(swin.begin(), swin.end(), both.begin()));
  std::set<Edge> unordered;
  for (const Edge& e : both)
    unordered.insert({std::min(e.first, e.second), std::max(e.first, e.second)});
  EXPECT_EQ(unordered.size(), both.size());
  EXPECT_EQ(MakePairs(n, "auto", false, "", &sim), both);
  // Linear in N: the pair count per image stays bounded as the scene grows.
  for (int m : {32, 64, 128, 256}) {
    std::vector<int> p(m);
    for (int i = 0; i < m; ++i) p[i] = i;
    const ImageSimilarity s = LineSimilarity(m, p);
    const size_t count = MakePairs(m, "auto", true, "", &s).size();
    EXPECT_LE(count, static_cast<size_t>(2 * 6 * m)) << m;
    EXPECT_TRUE(IsConnected(m, MakePairs(m, "auto", false, "", &s)));
  }
  EXPECT_THROW(MakePairs(n, "retrieval-4"), Error);  // no similarities
  EXPECT_THROW(MakePairs(n, "retrieval-0", false, "", &sim), Error);
  EXPECT_THROW(MakePairs(n, "retrieval-x", false, "", &sim), Error);
  EXPECT_THROW(MakePairs(n, "swin-2+", false, "", &sim), Error);
  EXPECT_THROW(MakePairs(n, "swin-2+ring", false, "", &sim), Error);
  const ImageSimilarity small = LineSimilarity(4, {0, 1, 2, 3});
  EXPECT_THROW(MakePairs(n, "retrieval", false, "", &small), Error);
}

TEST(Neighbours, BothDirectionsOnceAndConnectivity) {
  const Edges edges = Parse("1,0 0,1 2,1 3,3");
  const auto adjacent = Neighbours(5, edges);
  EXPECT_EQ(adjacent[0], std::vector<int>({1}));
  EXPECT_EQ(adjacent[1], std::vector<int>({0, 2}));
  EXPECT_TRUE(adjacent[3].empty());
  EXPECT_FALSE(IsConnected(5, edges));
  EXPECT_TRUE(IsConnected(3, Parse("1,0 2,1")));
  EXPECT_THROW(Neighbours(2, Parse("0,2")), Error);
}

}  // namespace
}  // namespace test3r::align
