#include "test3r/io/safetensors.h"

#include <torch/torch.h>

#include <fstream>
#include <memory>

#include "test3r/io/safetensors_format.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace test3r::io {

const at::Tensor& TensorFile::at(const std::string& name) const {
  auto it = tensors.find(name);
  if (it == tensors.end()) Fail(path, ": missing tensor '", name, "'");
  return it->second;
}

static torch::Dtype ToTorch(DType dtype) {
  switch (dtype) {
    case DType::kF32:
      return torch::kFloat32;
    case DType::kF16:
      return torch::kFloat16;
    case DType::kBF16:
      return torch::kBFloat16;
  }
  return torch::kFloat32;
}

TensorFile LoadSafetensors(const std::string& path) {
  auto mapped = std::make_shared<MappedFile>(path);
  const SafetensorsHeader header = ParseSafetensorsHeader(mapped->data(), mapped->size(), path);
  TensorFile file;
  file.path = path;
  file.metadata = header.metadata;
  for (const auto& entry : header.tensors) {
    void* ptr = const_cast<char*>(mapped->data() + header.data_offset + entry.begin);
    auto keep_alive = mapped;
    at::Tensor t = torch::from_blob(
        ptr, entry.shape, [keep_alive](void*) {},
        torch::TensorOptions().dtype(ToTorch(entry.dtype)));
    file.tensors.emplace(entry.name, t);
  }
  return file;
}

void SaveSafetensors(const std::string& path, const std::map<std::string, at::Tensor>& tensors,
                     const std::map<std::string, std::string>& metadata) {
  std::vector<TensorEntry> entries;
  std::vector<at::Tensor> data;
  for (const auto& [name, tensor] : tensors) {
    at::Tensor t = tensor.detach().to(torch::kCPU);
    TensorEntry e;
    e.name = name;
    if (t.scalar_type() == torch::kFloat16) {
      e.dtype = DType::kF16;
    } else if (t.scalar_type() == torch::kBFloat16) {
      e.dtype = DType::kBF16;
    } else {
      e.dtype = DType::kF32;
      t = t.to(torch::kFloat32);
    }
    e.shape = t.sizes().vec();
    entries.push_back(e);
    data.push_back(t.contiguous());
  }
  const std::string header = BuildSafetensorsHeader(entries, metadata);
  WriteFileAtomic(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) Fail("cannot write ", path);
    out.write(header.data(), static_cast<std::streamsize>(header.size()));
    for (const auto& t : data) {
      out.write(static_cast<const char*>(t.data_ptr()), static_cast<std::streamsize>(t.nbytes()));
    }
    out.close();
    if (!out) Fail("cannot write ", path, ": write failed");
  });
}

}  // namespace test3r::io
