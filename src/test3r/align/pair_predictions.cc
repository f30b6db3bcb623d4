#include "test3r/align/pair_predictions.h"

#include <torch/torch.h>

#include "test3r/util/error.h"

namespace test3r::align {

PairStorage ParsePairStorage(const std::string& name) {
  if (name == "float32") return PairStorage::kFloat32;
  if (name == "compact") return PairStorage::kCompact;
  Fail("bad pair storage '", name, "' (expected compact or float32)");
}

const char* ToString(PairStorage storage) {
  return storage == PairStorage::kCompact ? "compact" : "float32";
}

at::Tensor CompactPoints(const at::Tensor& pts3d) {
  constexpr double kHalfMax = 65504;
  if (pts3d.scalar_type() == at::kHalf) return pts3d.contiguous();
  return pts3d.detach().clamp(-kHalfMax, kHalfMax).to(at::kHalf).contiguous();
}

at::Tensor CompactConfidence(const at::Tensor& conf) {
  return conf.detach().to(at::kBFloat16).contiguous();
}

void PairPredictions::Store(PairStorage storage) {
  torch::NoGradGuard no_grad;
  for (auto* list : {&pts3d_i, &pts3d_j}) {
    for (at::Tensor& t : *list) {
      t = storage == PairStorage::kCompact ? CompactPoints(t)
                                           : t.detach().to(at::kFloat).contiguous();
    }
  }
  for (auto* list : {&conf_i, &conf_j}) {
    for (at::Tensor& t : *list) {
      t = storage == PairStorage::kCompact ? CompactConfidence(t)
                                           : t.detach().to(at::kFloat).contiguous();
    }
  }
}

int64_t PairPredictions::Bytes() const {
  int64_t bytes = 0;
  for (const auto* list : {&pts3d_i, &conf_i, &pts3d_j, &conf_j})
    for (const at::Tensor& t : *list)
      if (t.defined()) bytes += t.numel() * static_cast<int64_t>(t.element_size());
  return bytes;
}

PairPredictions PairPredictions::FromStacked(const at::Tensor& edges, const at::Tensor& pts3d_i,
                                             const at::Tensor& conf_i, const at::Tensor& pts3d_j,
                                             const at::Tensor& conf_j) {
  if (edges.dim() != 2 || edges.size(1) != 2)
    Fail("pair edges: expected [E, 2], got ", edges.sizes());
  const int64_t e = edges.size(0);
  for (const at::Tensor* t : {&pts3d_i, &conf_i, &pts3d_j, &conf_j})
    if (t->dim() < 1 || t->size(0) != e) Fail("pair predictions: ", e, " edges but ", t->sizes());
  const at::Tensor idx = edges.to(torch::kCPU, torch::kFloat64).round().to(torch::kInt64);
  PairPredictions out;
  for (int64_t k = 0; k < e; ++k) {
    out.edges.emplace_back(static_cast<int>(idx[k][0].item<int64_t>()),
                           static_cast<int>(idx[k][1].item<int64_t>()));
    out.pts3d_i.push_back(pts3d_i[k]);
    out.conf_i.push_back(conf_i[k]);
    out.pts3d_j.push_back(pts3d_j[k]);
    out.conf_j.push_back(conf_j[k]);
  }
  return out;
}

}  // namespace test3r::align
