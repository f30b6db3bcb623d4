#pragma once

// Test-only helpers shared by the model and ttt test binaries (header only; not used by the
// libraries).

#include <string>

#include "test3r/model/config.h"

namespace test3r::model {

// A tiny RoPE network (32-d encoder, 16-d decoders, two heads each) for tests that need a whole
// Dust3r but no checkpoint.
inline ModelConfig TinyTestConfig(int enc_depth, int dec_depth,
                                  const std::string& head_type = "linear") {
  return ModelConfig::FromJson({{"enc_embed_dim", 32},
                                {"enc_depth", enc_depth},
                                {"enc_num_heads", 2},
                                {"dec_embed_dim", 16},
                                {"dec_depth", dec_depth},
                                {"dec_num_heads", 2},
                                {"head_type", head_type},
                                {"pos_embed", "RoPE100"}},
                               "test");
}

}  // namespace test3r::model
