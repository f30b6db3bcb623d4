#pragma once

// Test3R's visual prompts: Np learnable tokens prepended to the encoder's patch tokens.
//   deep (Test3R):      one set per encoder layer; before layer i the prompt slots hold P[i]
//                       (the paper's [_, E_i] = L_i([P_{i-1}, E_{i-1}])).
//   shallow (Test3R-S): P[0] inserted before layer 0, carried through all layers.
// Order "official" reproduces the Test3R repository instead of the paper: P[i] is written AFTER
// block i for 0 < i < depth-1, so block 1 sees block 0's output in the prompt slots, block i >= 2
// sees P[i-1] and the last set is never used.
// Prompt tokens sit at RoPE position (0, 0), the patches at their grid position + (1, 1) inside the
// encoder; the decoder sees the unshifted positions, and the prompts are dropped after enc_norm.
// Prompts are never part of a model checkpoint: they live in their own safetensors file.

#include <ATen/core/Tensor.h>

#include <string>

namespace test3r::model {

enum class PromptVariant { kDeep, kShallow };
enum class PromptOrder { kPaper, kOfficial };

struct Prompts {
  at::Tensor tokens;  // [L, Np, D]: L = encoder depth (deep) or 1 (shallow)
  PromptVariant variant = PromptVariant::kDeep;
  PromptOrder order = PromptOrder::kPaper;

  int64_t length() const { return tokens.defined() ? tokens.size(1) : 0; }
  bool active() const { return length() > 0; }
};

// Prompt tokens per layer: the paper uses 32; the bound keeps a typo from allocating gigabytes.
inline constexpr int64_t kMaxPromptLength = 1024;

// Zero-initialised prompts, as in the paper and the official code.
Prompts ZeroPrompts(int64_t encoder_depth, int64_t embed_dim, int64_t length, PromptVariant variant,
                    PromptOrder order = PromptOrder::kPaper);

const char* ToString(PromptVariant v);
const char* ToString(PromptOrder o);
PromptVariant ParsePromptVariant(const std::string& s);  // deep | shallow, Error otherwise
PromptOrder ParsePromptOrder(const std::string& s);      // paper | official, Error otherwise

// A safetensors file with one tensor "prompts" [L, Np, D] and metadata "variant", "order".
void SavePrompts(const std::string& path, const Prompts& prompts);
// Checks the shape against the encoder (depth, width) and names the file in every error.
Prompts LoadPrompts(const std::string& path, int64_t encoder_depth, int64_t embed_dim);

}  // namespace test3r::model
