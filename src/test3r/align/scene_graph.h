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

// Cosine similarities of the images' global descriptors, row-major num_images x num_images
// (recon::ImageSimilarities computes them from the encoder tokens): what the retrieval graphs use.
struct ImageSimilarity {
  int num_images = 0;
  std::vector<float> values;
  float operator()(int i, int j) const { return values[static_cast<size_t>(i) * num_images + j]; }
};

// Beyond upstream's names:
//   "retrieval[-K]"  each image with its K (default 4) most similar images, plus the maximum
//                    spanning tree of the similarities, so that the graph is connected whatever
//                    the descriptors say: O(N K) pairs, for photos in any order;
//   "A+B[+...]"      the union of the graphs' pairs (first occurrence kept, (i, j) and (j, i)
//                    counted once), e.g. "swin-2-noncyclic+retrieval-4";
//   "auto"           ResolveSceneGraph's choice for the number of images.
// Retrieval graphs need `similarity` (an Error without it).
std::vector<Edge> MakePairs(int num_images, const std::string& scene_graph = "complete",
                            bool symmetrize = true, const std::string& prefilter = "",
                            const ImageSimilarity* similarity = nullptr);

// "auto" up to this many images is the complete graph (N (N - 1) pairs: 240 for 16 images);
// above, kAutoSparseGraph: the sequence order photos are usually taken in (two neighbours each
// way) plus retrieval edges for the loops a sequence closes, O(N) pairs.
inline constexpr int kAutoCompleteMaxImages = 16;
inline constexpr const char* kAutoSparseGraph = "swin-2-noncyclic+retrieval-4";
// `scene_graph` with "auto" replaced by the graph it stands for at `num_images` images.
std::string ResolveSceneGraph(const std::string& scene_graph, int num_images);
// Whether MakePairs needs the images' similarities for this (resolved) graph.
bool NeedsSimilarity(const std::string& scene_graph);

// The images adjacent to each image in `edges` (either direction), ascending, without repeats.
std::vector<std::vector<int>> Neighbours(int num_images, const std::vector<Edge>& edges);
// Whether every image is reachable from image 0 through `edges`.
bool IsConnected(int num_images, const std::vector<Edge>& edges);

}  // namespace test3r::align
