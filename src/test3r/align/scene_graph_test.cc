#include "test3r/align/scene_graph.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace test3r::align
