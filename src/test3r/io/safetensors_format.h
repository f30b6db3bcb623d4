#pragma once

// The safetensors container, parsed without LibTorch (so the parser can be fuzzed and sanitised
// on its own): 8-byte little-endian header length N, N bytes of JSON, then the raw data area.

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace test3r::io {

enum class DType { kF32, kF16, kBF16 };

size_t DTypeSize(DType dtype);
const char* DTypeName(DType dtype);  // "F32", "F16", "BF16"

struct TensorEntry {
  std::string name;
  DType dtype = DType::kF32;
  std::vector<int64_t> shape;
  size_t begin = 0;  // offsets relative to the start of the data area
  size_t end = 0;
};

struct SafetensorsHeader {
  std::vector<TensorEntry> tensors;  // sorted by name
  std::map<std::string, std::string> metadata;
  size_t data_offset = 0;  // absolute offset of the data area in the file
};

// Validates everything that can be checked from the header and the file size: header length within
// the file, valid JSON, supported dtypes, byte size = numel x dtype size, offsets inside the data
// area, no overlapping tensors. `path` is only used in the one-line error messages.
SafetensorsHeader ParseSafetensorsHeader(const char* data, size_t size, const std::string& path);

// Serialises a header for tensors laid out back to back in the given order (begin/end are
// computed).
std::string BuildSafetensorsHeader(std::vector<TensorEntry>& tensors,
                                   const std::map<std::string, std::string>& metadata);

}  // namespace test3r::io
