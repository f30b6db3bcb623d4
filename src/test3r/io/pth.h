#pragma once

// Reads the official DUSt3R / MASt3R training checkpoints (torch.save zip archives:
// <archive>/data.pkl plus one <archive>/data/<key> record per storage) without Python.

#include <ATen/core/Tensor.h>

#include <map>
#include <string>

namespace test3r::io {

struct PthCheckpoint {
  // The 'model' entry of the checkpoint dict (or the top level itself when it is a state dict).
  // CPU tensors with the saved dtype, sizes, strides and storage offset; tensors that came from the
  // same storage share it, as they did when saved. Entries that are not tensors are skipped.
  std::map<std::string, at::Tensor> state_dict;
  std::string model_string;  // args.model, e.g. "AsymmetricCroCo3DStereo(...)"; "" if absent
};

// Nothing is executed: the pickle is parsed by the torch-free unpickler of pickle.h and only the
// tensor-rebuild functions and storages of torch.save are interpreted. Anything wrong (not a zip,
// legacy non-zip format, missing data.pkl or storage record, unsupported storage type, a tensor
// outside its storage, no state dict) is a one-line test3r::Error naming the file (and the tensor).
PthCheckpoint LoadPth(const std::string& path);

}  // namespace test3r::io
