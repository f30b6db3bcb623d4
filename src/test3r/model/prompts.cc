#include "test3r/model/prompts.h"

#include <torch/torch.h>

#include "test3r/io/safetensors.h"
#include "test3r/util/error.h"
#include "test3r/util/finite.h"

namespace test3r::model {

Prompts ZeroPrompts(int64_t depth, int64_t dim, int64_t length, PromptVariant variant,
                    PromptOrder order) {
  if (length < 0 || length > kMaxPromptLength)
    Fail("prompt length ", length, " must be in [0, ", kMaxPromptLength, "]");
  Prompts p;
  p.variant = variant;
  p.order = order;
  p.tokens = torch::zeros({variant == PromptVariant::kDeep ? depth : 1, length, dim});
  return p;
}

const char* ToString(PromptVariant v) { return v == PromptVariant::kDeep ? "deep" : "shallow"; }
const char* ToString(PromptOrder o) { return o == PromptOrder::kPaper ? "paper" : "official"; }

PromptVariant ParsePromptVariant(const std::string& s) {
  if (s == "deep") return PromptVariant::kDeep;
  if (s == "shallow") return PromptVariant::kShallow;
  Fail("prompt variant '", s, "': expected deep or shallow");
}

PromptOrder ParsePromptOrder(const std::string& s) {
  if (s == "paper") return PromptOrder::kPaper;
  if (s == "official") return PromptOrder::kOfficial;
  Fail("prompt order '", s, "': expected paper or official");
}

void SavePrompts(const std::string& path, const Prompts& p) {
  io::SaveSafetensors(path, {{"prompts", p.tokens.detach().to(torch::kCPU, torch::kFloat32)}},
                      {{"variant", ToString(p.variant)}, {"order", ToString(p.order)}});
}

Prompts LoadPrompts(const std::string& path, int64_t depth, int64_t dim) {
  const io::TensorFile file = io::LoadSafetensors(path);
  Prompts p;
  p.tokens = file.at("prompts").to(torch::kFloat32).clone();
  auto meta = [&](const std::string& key, const std::string& fallback) {
    auto it = file.metadata.find(key);
    return it == file.metadata.end() ? fallback : it->second;
  };
  try {
    p.variant = ParsePromptVariant(meta("variant", "deep"));
    p.order = ParsePromptOrder(meta("order", "paper"));
  } catch (const Error& e) {
    Fail(path, ": ", e.what());
  }
  const at::Tensor& t = p.tokens;
  CheckFinite(t, path + ": tensor prompts");
  const int64_t layers = p.variant == PromptVariant::kDeep ? depth : 1;
  if (t.dim() != 3 || t.size(0) != layers || t.size(2) != dim) {
    Fail(path, ": prompts of shape ", t.sizes(), " do not fit this encoder (", ToString(p.variant),
         " prompts need [", layers, ", Np, ", dim, "])");
  }
  return p;
}

}  // namespace test3r::model
