// The safetensors container header (checkpoints and --save-pairs files): length prefix, JSON
// header, dtypes, shapes, offsets. A header that passes must describe tensors inside the data.

#include <cstdlib>

#include "fuzz/fuzz_main.h"
#include "test3r/io/safetensors_format.h"

void FuzzOne(const std::string& input) {
  const auto header = test3r::io::ParseSafetensorsHeader(input.data(), input.size(), "fuzz");
  for (const auto& t : header.tensors) {
    if (t.begin > t.end || header.data_offset + t.end > input.size()) std::abort();
  }
}
