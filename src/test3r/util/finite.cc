#include "test3r/util/finite.h"

#include <torch/torch.h>

#include <sstream>

#include "test3r/util/error.h"

namespace test3r {
namespace {

// The first element (in row-major order) where `bad` holds, as "[i, j, ...]".
std::string FirstIndex(const at::Tensor& bad, const at::Tensor& t, double* value) {
  const int64_t flat = bad.reshape({-1}).to(torch::kByte).argmax().item<int64_t>();
  *value = t.reshape({-1})[flat].item<double>();
  std::ostringstream s;
  s << "[";
  int64_t rest = flat;
  std::vector<int64_t> index(t.dim());
  for (int64_t d = t.dim() - 1; d >= 0; --d) {
    index[d] = rest % t.size(d);
    rest /= t.size(d);
  }
  for (size_t d = 0; d < index.size(); ++d) s << (d ? ", " : "") << index[d];
  s << "]";
  return s.str();
}

}  // namespace

void CheckFinite(const at::Tensor& t, const std::string& what) {
  if (!t.defined() || !t.is_floating_point() || t.numel() == 0) return;
  const at::Tensor bad = torch::isfinite(t).logical_not();
  if (!bad.any().item<bool>()) return;
  double v = 0;
  const std::string index = FirstIndex(bad, t, &v);
  Fail(what, ": non-finite value ", v, " at index ", index);
}

void CheckPositive(const at::Tensor& t, const std::string& what) {
  CheckFinite(t, what);
  if (!t.defined() || t.numel() == 0) return;
  const at::Tensor bad = t <= 0;
  if (!bad.any().item<bool>()) return;
  double v = 0;
  const std::string index = FirstIndex(bad, t, &v);
  Fail(what, ": value ", v, " at index ", index, " is not positive");
}

}  // namespace test3r
