#pragma once

#include <ATen/core/Tensor.h>

#include <map>
#include <string>

namespace test3r::io {

// NumPy .npy (format 1.0, little-endian, C order) of a float32 / float64 / uint8 / int64 / bool
// tensor, written atomically.
std::string NpyBytes(const at::Tensor& tensor);
void SaveNpy(const std::string& path, const at::Tensor& tensor);
// Reads .npy files of those dtypes (for tests and for tools that exchange arrays with numpy).
at::Tensor LoadNpy(const std::string& path);

// An uncompressed .npz (zip of .npy members), as numpy.savez writes, atomically.
void SaveNpz(const std::string& path, const std::map<std::string, at::Tensor>& arrays);

}  // namespace test3r::io
