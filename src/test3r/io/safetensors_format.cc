#include "test3r/io/safetensors_format.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "test3r/util/error.h"

namespace test3r::io {

size_t DTypeSize(DType dtype) {
  switch (dtype) {
    case DType::kF32:
      return 4;
    case DType::kF16:
    case DType::kBF16:
      return 2;
  }
  return 0;
}

const char* DTypeName(DType dtype) {
  switch (dtype) {
    case DType::kF32:
      return "F32";
    case DType::kF16:
      return "F16";
    case DType::kBF16:
      return "BF16";
  }
  return "?";
}

static bool ParseDType(const std::string& s, DType* out) {
  if (s == "F32")
    *out = DType::kF32;
  else if (s == "F16")
    *out = DType::kF16;
  else if (s == "BF16")
    *out = DType::kBF16;
  else
    return false;
  return true;
}

SafetensorsHeader ParseSafetensorsHeader(const char* data, size_t size, const std::string& path) {
  if (size < 8)
    Fail(path, ": not a safetensors file (", size,
         " bytes, shorter than the 8-byte header length)");
  uint64_t header_len = 0;
  for (int i = 7; i >= 0; --i) header_len = (header_len << 8) | static_cast<unsigned char>(data[i]);
  if (header_len > size - 8) {
    Fail(path, ": safetensors header length ", header_len, " runs past the end of the file (", size,
         " bytes)");
  }
  SafetensorsHeader header;
  header.data_offset = 8 + static_cast<size_t>(header_len);
  const size_t data_size = size - header.data_offset;

  nlohmann::json json;
  try {
    json = nlohmann::json::parse(data + 8, data + 8 + header_len);
  } catch (const std::exception& e) {
    Fail(path, ": safetensors header is not valid JSON (", e.what(), ")");
  }
  if (!json.is_object()) Fail(path, ": safetensors header is not a JSON object");

  for (auto it = json.begin(); it != json.end(); ++it) {
    const std::string& name = it.key();
    const nlohmann::json& value = it.value();
    if (name == "__metadata__") {
      if (!value.is_object()) Fail(path, ": safetensors __metadata__ is not an object");
      for (auto m = value.begin(); m != value.end(); ++m) {
        if (!m.value().is_string())
          Fail(path, ": safetensors metadata '", m.key(), "' is not a string");
        header.metadata[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    if (!value.is_object() || !value.contains("dtype") || !value.contains("shape") ||
        !value.contains("data_offsets")) {
      Fail(path, ": tensor '", name, "' lacks dtype, shape or data_offsets");
    }
    TensorEntry entry;
    entry.name = name;
    const auto& dtype = value["dtype"];
    if (!dtype.is_string() || !ParseDType(dtype.get<std::string>(), &entry.dtype)) {
      Fail(path, ": tensor '", name, "' has unsupported dtype ", dtype.dump(),
           " (expected F32, F16 or BF16)");
    }
    const auto& shape = value["shape"];
    if (!shape.is_array()) Fail(path, ": tensor '", name, "' has a shape that is not a list");
    uint64_t numel = 1;
    for (const auto& d : shape) {
      if (!d.is_number_integer() || d.get<int64_t>() < 0) {
        Fail(path, ": tensor '", name, "' has an invalid dimension ", d.dump());
      }
      const uint64_t dim = d.get<uint64_t>();
      if (dim != 0 && numel > std::numeric_limits<uint64_t>::max() / 8 / dim) {
        Fail(path, ": tensor '", name, "' shape overflows");
      }
      numel *= dim;
      entry.shape.push_back(static_cast<int64_t>(dim));
    }
    const auto& offsets = value["data_offsets"];
    if (!offsets.is_array() || offsets.size() != 2 || !offsets[0].is_number_unsigned() ||
        !offsets[1].is_number_unsigned()) {
      Fail(path, ": tensor '", name, "' has invalid data_offsets ", offsets.dump());
    }
    const uint64_t begin = offsets[0].get<uint64_t>();
    const uint64_t end = offsets[1].get<uint64_t>();
    if (begin > end || end > data_size) {
      Fail(path, ": tensor '", name, "' data_offsets [", begin, ", ", end,
           "] lie outside the data area (", data_size, " bytes)");
    }
    const uint64_t expected = numel * DTypeSize(entry.dtype);
    if (end - begin != expected) {
      Fail(path, ": tensor '", name, "' holds ", end - begin,
           " bytes but its shape and dtype need ", expected);
    }
    entry.begin = static_cast<size_t>(begin);
    entry.end = static_cast<size_t>(end);
    header.tensors.push_back(std::move(entry));
  }

  std::vector<const TensorEntry*> by_offset;
  for (const auto& t : header.tensors) by_offset.push_back(&t);
  std::sort(by_offset.begin(), by_offset.end(), [](const TensorEntry* a, const TensorEntry* b) {
    return a->begin != b->begin ? a->begin < b->begin : a->end < b->end;
  });
  for (size_t i = 1; i < by_offset.size(); ++i) {
    const TensorEntry* prev = by_offset[i - 1];
    const TensorEntry* cur = by_offset[i];
    if (cur->begin < prev->end) {
      Fail(path, ": tensors '", prev->name, "' and '", cur->name, "' overlap in the data area");
    }
  }
  std::sort(header.tensors.begin(), header.tensors.end(),
            [](const TensorEntry& a, const TensorEntry& b) { return a.name < b.name; });
  return header;
}

std::string BuildSafetensorsHeader(std::vector<TensorEntry>& tensors,
                                   const std::map<std::string, std::string>& metadata) {
  nlohmann::json json = nlohmann::json::object();
  if (!metadata.empty()) json["__metadata__"] = metadata;
  size_t offset = 0;
  for (auto& t : tensors) {
    size_t numel = 1;
    for (int64_t d : t.shape) numel *= static_cast<size_t>(d);
    t.begin = offset;
    t.end = offset + numel * DTypeSize(t.dtype);
    offset = t.end;
    json[t.name] = {
        {"dtype", DTypeName(t.dtype)}, {"shape", t.shape}, {"data_offsets", {t.begin, t.end}}};
  }
  std::string text = json.dump();
  while ((text.size() + 8) % 8 != 0) text.push_back(' ');
  std::string out(8, '\0');
  uint64_t len = text.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((len >> (8 * i)) & 0xff);
  return out + text;
}

}  // namespace test3r::io
