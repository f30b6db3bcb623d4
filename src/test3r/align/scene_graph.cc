#include "test3r/align/scene_graph.h"

#include <cstdint>
#include <cstdlib>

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

// int(scene_graph.split('-')[1]) with upstream's fallback to `fallback` when that fails.
int WindowSize(const std::string& scene_graph, int fallback) {
  const size_t dash = scene_graph.find('-');
  if (dash == std::string::npos) return fallback;
  const size_t end = scene_graph.find('-', dash + 1);
  const std::string field =
      scene_graph.substr(dash + 1, end == std::string::npos ? std::string::npos : end - dash - 1);
  if (field.empty()) return fallback;
  char* stop = nullptr;
  const long value = std::strtol(field.c_str(), &stop, 10);
  if (*stop != '\0') return fallback;
  return static_cast<int>(value);
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool StartsWith(const std::string& s, const std::string& prefix) {
  return s.compare(0, prefix.size(), prefix) == 0;
}

int PyMod(int a, int n) { return ((a % n) + n) % n; }

}  // namespace

std::vector<Edge> MakePairs(int n, const std::string& scene_graph, bool symmetrize,
                            const std::string& prefilter) {
  if (n < 2) Fail("scene graph: need at least 2 images, got ", n);
  if (n > kMaxSceneImages)
    Fail("scene graph: ", n, " images, at most ", kMaxSceneImages, " in one scene");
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
      const std::string field = scene_graph.substr(scene_graph.find('-') + 1);
      char* stop = nullptr;
      const long value = std::strtol(field.c_str(), &stop, 10);
      if (field.empty() || *stop != '\0') Fail("scene graph '", scene_graph, "': bad reference");
      ref = static_cast<int>(value);
    }
    if (ref < 0 || ref >= n)
      Fail("scene graph '", scene_graph, "': reference image ", ref, " not in [0, ", n, ")");
    for (int j = 0; j < n; ++j)
      if (j != ref) pairs.emplace_back(ref, j);
  } else {
    Fail("unknown scene graph '", scene_graph,
         "' (expected complete, swin[-K][-noncyclic], logwin[-K][-noncyclic] or oneref[-I])");
  }
  if (symmetrize) {
    const size_t count = pairs.size();
    for (size_t k = 0; k < count; ++k) pairs.emplace_back(pairs[k].second, pairs[k].first);
  }
  if (!prefilter.empty()) {
    const bool seq = StartsWith(prefilter, "seq"), cyc = StartsWith(prefilter, "cyc");
    char* stop = nullptr;
    const std::string field = prefilter.size() > 3 ? prefilter.substr(3) : "";
    const long thr = std::strtol(field.c_str(), &stop, 10);
    if ((!seq && !cyc) || field.empty() || *stop != '\0')
      Fail("bad pair prefilter '", prefilter, "' (expected seqN or cycN)");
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
