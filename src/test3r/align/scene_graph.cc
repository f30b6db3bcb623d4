#include "test3r/align/scene_graph.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <numeric>
#include <optional>
#include <set>

#include "test3r/util/error.h"

namespace test3r::align {
namespace {

// hash((a, b)) of CPython >= 3.8 for two small non-negative ints (hash(k) == k): the xxHash-based
// tuple hash on 64-bit builds.
int64_t PyTupleHash(int64_t a, int64_t b) {
  constexpr uint64_t kPrime1 = 11400714785074694791ULL;
  constexpr uint64_t kPrime2 = 14029467366897019727ULL;
  constexpr uint64_t kPrime5 = 2870177450012600261ULL;
  uint64_t acc = kPrime5;
  for (const int64_t item : {a, b}) {
    acc += static_cast<uint64_t>(item) * kPrime2;
    acc = (acc << 31) | (acc >> 33);
    acc *= kPrime1;
  }
  acc += 2ULL ^ (kPrime5 ^ 3527539ULL);
  if (acc == static_cast<uint64_t>(-1)) return 1546275796;
  return static_cast<int64_t>(acc);
}

// Just enough of CPython's set (Objects/setobject.c: open addressing with 9 linear probes, then
// perturbed probing; grows to the next power of two above 4 * used when fill * 5 >= mask * 3) to
// reproduce the iteration order of a set of int pairs built by successive add() calls.
class PySetOfPairs {
 public:
  PySetOfPairs() : table_(8) {}

  void Add(const Edge& key) {
    const int64_t hash = PyTupleHash(key.first, key.second);
    const size_t mask = table_.size() - 1;
    size_t i = static_cast<size_t>(hash) & mask;
    size_t perturb = static_cast<size_t>(hash);
    while (true) {
      const size_t probes = (i + kLinearProbes <= mask) ? kLinearProbes : 0;
      for (size_t p = 0; p <= probes; ++p) {
        Slot& slot = table_[i + p];
        if (!slot.used) {
          slot = Slot{true, hash, key};
          ++fill_;
          if (fill_ * 5 >= mask * 3) Resize(fill_ > 50000 ? fill_ * 2 : fill_ * 4);
          return;
        }
        if (slot.hash == hash && slot.key == key) return;  // already present
      }
      perturb >>= kPerturbShift;
      i = (i * 5 + 1 + perturb) & mask;
    }
  }

  std::vector<Edge> Items() const {
    std::vector<Edge> out;
    for (const Slot& slot : table_)
      if (slot.used) out.push_back(slot.key);
    return out;
  }

 private:
  static constexpr size_t kLinearProbes = 9;
  static constexpr size_t kPerturbShift = 5;
  struct Slot {
    bool used = false;
    int64_t hash = 0;
    Edge key;
  };

  void Resize(size_t min_used) {
    size_t size = 8;
    while (size <= min_used) size <<= 1;
    std::vector<Slot> old(size);
    old.swap(table_);
    const size_t mask = size - 1;
    for (const Slot& slot : old) {  // set_insert_clean, in old-table order
      if (!slot.used) continue;
      size_t i = static_cast<size_t>(slot.hash) & mask;
      size_t perturb = static_cast<size_t>(slot.hash);
      while (true) {
        if (!table_[i].used) break;
        bool placed = false;
        if (i + kLinearProbes <= mask) {
          for (size_t p = 1; p <= kLinearProbes; ++p) {
            if (!table_[i + p].used) {
              i += p;
              placed = true;
              break;
            }
          }
        }
        if (placed) break;
        perturb >>= kPerturbShift;
        i = (i * 5 + 1 + perturb) & mask;
      }
      table_[i] = slot;
    }
  }

  std::vector<Slot> table_;
  size_t fill_ = 0;
};

// The integer that the whole of `field` spells (strtol's syntax), or none.
std::optional<long> WholeInteger(const std::string& field) {
  if (field.empty()) return std::nullopt;
  char* stop = nullptr;
  const long value = std::strtol(field.c_str(), &stop, 10);
  if (*stop != '\0') return std::nullopt;
  return value;
}

// int(scene_graph.split('-')[1]) with upstream's fallback to `fallback` when that fails.
int WindowSize(const std::string& scene_graph, int fallback) {
  const size_t dash = scene_graph.find('-');
  if (dash == std::string::npos) return fallback;
  const size_t end = scene_graph.find('-', dash + 1);
  const std::string field =
      scene_graph.substr(dash + 1, end == std::string::npos ? std::string::npos : end - dash - 1);
  return static_cast<int>(WholeInteger(field).value_or(fallback));
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool StartsWith(const std::string& s, const std::string& prefix) {
  return s.compare(0, prefix.size(), prefix) == 0;
}

int PyMod(int a, int n) { return ((a % n) + n) % n; }

std::vector<std::string> SplitUnion(const std::string& scene_graph) {
  std::vector<std::string> parts;
  size_t begin = 0;
  while (true) {
    const size_t plus = scene_graph.find('+', begin);
    parts.push_back(scene_graph.substr(begin, plus == std::string::npos ? plus : plus - begin));
    if (plus == std::string::npos) return parts;
    begin = plus + 1;
  }
}

// K nearest neighbours of every image by similarity (ties to the lower index), then the edges of
// the maximum spanning tree (Prim's, dense: N <= kMaxSceneImages) that the neighbours lack.
std::vector<Edge> RetrievalPairs(int n, const std::string& scene_graph,
                                 const ImageSimilarity* similarity) {
  if (similarity == nullptr)
    Fail("scene graph '", scene_graph, "' needs the images' similarities (encoder descriptors)");
  if (similarity->num_images != n ||
      similarity->values.size() != static_cast<size_t>(n) * static_cast<size_t>(n))
    Fail("scene graph '", scene_graph, "': similarities of ", similarity->num_images,
         " images for ", n);
  int k = 4;
  if (scene_graph != "retrieval") {
    const std::string prefix = "retrieval-";
    const std::optional<long> value = StartsWith(scene_graph, prefix)
                                          ? WholeInteger(scene_graph.substr(prefix.size()))
                                          : std::nullopt;
    if (!value || *value < 1)
      Fail("scene graph '", scene_graph, "': expected retrieval or retrieval-K with K >= 1");
    k = static_cast<int>(std::min<long>(*value, n - 1));
  }
  std::set<Edge> seen;
  std::vector<Edge> pairs;
  auto add = [&](int i, int j) {
    const Edge key{std::min(i, j), std::max(i, j)};
    if (seen.insert(key).second) pairs.push_back(key);
  };
  std::vector<int> order;
  for (int i = 0; i < n; ++i) {
    order.resize(n);
    std::iota(order.begin(), order.end(), 0);
    order.erase(order.begin() + i);
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return (*similarity)(i, a) > (*similarity)(i, b); });
    for (int r = 0; r < k; ++r) add(i, order[r]);
  }
  std::vector<bool> in_tree(n, false);
  std::vector<float> best(n, -std::numeric_limits<float>::infinity());
  std::vector<int> parent(n, -1);
  best[0] = std::numeric_limits<float>::infinity();
  for (int step = 0; step < n; ++step) {
    int next = -1;
    for (int v = 0; v < n; ++v)
      if (!in_tree[v] && (next < 0 || best[v] > best[next])) next = v;
    in_tree[next] = true;
    if (parent[next] >= 0) add(parent[next], next);
    for (int v = 0; v < n; ++v) {
      if (!in_tree[v] && (*similarity)(next, v) > best[v]) {
        best[v] = (*similarity)(next, v);
        parent[v] = next;
      }
    }
  }
  return pairs;
}

std::vector<Edge> UpstreamPairs(int n, const std::string& scene_graph) {
  std::vector<Edge> pairs;
  if (scene_graph == "complete") {
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < i; ++j) pairs.emplace_back(i, j);
  } else if (StartsWith(scene_graph, "swin")) {
    const bool cyclic = !EndsWith(scene_graph, "noncyclic");
    const int winsize = WindowSize(scene_graph, 3);
    PySetOfPairs ids;
    for (int i = 0; i < n; ++i) {
      for (int j = 1; j <= winsize; ++j) {
        int idx = i + j;
        if (cyclic) idx = PyMod(idx, n);
        if (idx >= n) continue;
        ids.Add(i < idx ? Edge{i, idx} : Edge{idx, i});
      }
    }
    pairs = ids.Items();
  } else if (StartsWith(scene_graph, "logwin")) {
    const bool cyclic = !EndsWith(scene_graph, "noncyclic");
    const int winsize = WindowSize(scene_graph, 3);
    PySetOfPairs ids;
    for (int i = 0; i < n; ++i) {
      std::vector<int> candidates;
      for (int k = 0; k < winsize; ++k) candidates.push_back(i - (1 << k));
      for (int k = 0; k < winsize; ++k) candidates.push_back(i + (1 << k));
      for (int j : candidates) {
        if (cyclic) j = PyMod(j, n);
        if (j < 0 || j >= n || j == i) continue;
        ids.Add(i < j ? Edge{i, j} : Edge{j, i});
      }
    }
    pairs = ids.Items();
  } else if (StartsWith(scene_graph, "oneref")) {
    int ref = 0;
    if (scene_graph.find('-') != std::string::npos) {
      const std::optional<long> value = WholeInteger(scene_graph.substr(scene_graph.find('-') + 1));
      if (!value) Fail("scene graph '", scene_graph, "': bad reference");
      ref = static_cast<int>(*value);
    }
    if (ref < 0 || ref >= n)
      Fail("scene graph '", scene_graph, "': reference image ", ref, " not in [0, ", n, ")");
    for (int j = 0; j < n; ++j)
      if (j != ref) pairs.emplace_back(ref, j);
  } else {
    Fail("unknown scene graph '", scene_graph,
         "' (expected complete, swin[-K][-noncyclic], logwin[-K][-noncyclic], oneref[-I], "
         "retrieval[-K], auto, or a union A+B)");
  }
  return pairs;
}

}  // namespace

std::string ResolveSceneGraph(const std::string& scene_graph, int num_images) {
  if (scene_graph != "auto") return scene_graph;
  return num_images <= kAutoCompleteMaxImages ? "complete" : kAutoSparseGraph;
}

bool NeedsSimilarity(const std::string& scene_graph) {
  for (const std::string& part : SplitUnion(scene_graph))
    if (StartsWith(part, "retrieval")) return true;
  return false;
}

std::vector<std::vector<int>> Neighbours(int n, const std::vector<Edge>& edges) {
  std::vector<std::set<int>> sets(static_cast<size_t>(std::max(n, 0)));
  for (const Edge& e : edges) {
    if (e.first < 0 || e.second < 0 || e.first >= n || e.second >= n)
      Fail("scene graph: edge (", e.first, ", ", e.second, ") outside ", n, " images");
    if (e.first == e.second) continue;
    sets[e.first].insert(e.second);
    sets[e.second].insert(e.first);
  }
  std::vector<std::vector<int>> out;
  for (const auto& s : sets) out.emplace_back(s.begin(), s.end());
  return out;
}

bool IsConnected(int n, const std::vector<Edge>& edges) {
  if (n <= 1) return true;
  const std::vector<std::vector<int>> adjacent = Neighbours(n, edges);
  std::vector<bool> reached(n, false);
  std::vector<int> stack{0};
  reached[0] = true;
  int count = 1;
  while (!stack.empty()) {
    const int v = stack.back();
    stack.pop_back();
    for (int w : adjacent[v]) {
      if (!reached[w]) {
        reached[w] = true;
        ++count;
        stack.push_back(w);
      }
    }
  }
  return count == n;
}

std::vector<Edge> MakePairs(int n, const std::string& scene_graph_in, bool symmetrize,
                            const std::string& prefilter, const ImageSimilarity* similarity) {
  if (n < 2) Fail("scene graph: need at least 2 images, got ", n);
  if (n > kMaxSceneImages)
    Fail("scene graph: ", n, " images, at most ", kMaxSceneImages, " in one scene");
  const std::string scene_graph = ResolveSceneGraph(scene_graph_in, n);
  std::vector<Edge> pairs;
  const std::vector<std::string> parts = SplitUnion(scene_graph);
  if (parts.size() == 1 && !StartsWith(scene_graph, "retrieval")) {
    pairs = UpstreamPairs(n, scene_graph);  // upstream's order, bit for bit
  } else {
    std::set<Edge> seen;
    for (const std::string& part : parts) {
      if (part.empty() || part == "auto")
        Fail("scene graph '", scene_graph, "': bad part '", part, "'");
      const std::vector<Edge> edges = StartsWith(part, "retrieval")
                                          ? RetrievalPairs(n, part, similarity)
                                          : UpstreamPairs(n, part);
      for (const Edge& e : edges)
        if (seen.insert({std::min(e.first, e.second), std::max(e.first, e.second)}).second)
          pairs.push_back(e);
    }
  }
  if (symmetrize) {
    const size_t count = pairs.size();
    for (size_t k = 0; k < count; ++k) pairs.emplace_back(pairs[k].second, pairs[k].first);
  }
  if (!prefilter.empty()) {
    const bool seq = StartsWith(prefilter, "seq"), cyc = StartsWith(prefilter, "cyc");
    const std::optional<long> value = WholeInteger(prefilter.size() > 3 ? prefilter.substr(3) : "");
    if ((!seq && !cyc) || !value)
      Fail("bad pair prefilter '", prefilter, "' (expected seqN or cycN)");
    const long thr = *value;
    int m = 0;  // number of images as upstream counts it: max index + 1
    for (const Edge& e : pairs) m = std::max(m, std::max(e.first, e.second) + 1);
    std::vector<Edge> kept;
    for (const Edge& e : pairs) {
      int dis = std::abs(e.first - e.second);
      if (cyc)
        dis = std::min({dis, std::abs(e.first + m - e.second), std::abs(e.first - m - e.second)});
      if (dis <= thr) kept.push_back(e);
    }
    pairs.swap(kept);
  }
  return pairs;
}

}  // namespace test3r::align
