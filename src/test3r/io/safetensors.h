#pragma once

#include <ATen/core/Tensor.h>

#include <map>
#include <string>

namespace test3r::io {

// A named set of tensors plus string metadata, as stored in a safetensors file.
struct TensorFile {
  std::map<std::string, at::Tensor> tensors;
  std::map<std::string, std::string> metadata;

  // The tensor `name`, or an Error naming the file and the tensor.
  const at::Tensor& at(const std::string& name) const;
  bool has(const std::string& name) const { return tensors.count(name) > 0; }
  std::string path;
};

// Memory-maps the file; the tensors are zero-copy views that keep the mapping alive.
TensorFile LoadSafetensors(const std::string& path);

// Writes contiguous CPU copies (float32 / float16 / bfloat16 kept as they are; other dtypes are
// stored as float32) atomically.
void SaveSafetensors(const std::string& path, const std::map<std::string, at::Tensor>& tensors,
                     const std::map<std::string, std::string>& metadata = {});

}  // namespace test3r::io
