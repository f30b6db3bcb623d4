#pragma once

// Finding, reading and validating checkpoints: a directory with model.safetensors + config.json,
// a .safetensors file with config.json beside it, or an official .pth (torch.save) checkpoint.

#include <ATen/core/Tensor.h>

#include <map>
#include <string>
#include <vector>

#include "test3r/model/config.h"
#include "test3r/model/dust3r.h"

namespace test3r::model {

struct Checkpoint {
  ModelConfig config;  // with the DPT dims inferred from the tensor shapes
  std::map<std::string, at::Tensor> tensors;
  std::string weights_path;  // the tensor file actually read
  std::string config_path;   // config.json, or the .pth itself (model string)
  std::string dtype;         // storage dtype(s) of the weights, e.g. "F32" or "F16"
};

Checkpoint ReadCheckpoint(const std::string& path);

// Fills the DPT dims that config.json does not carry from the head tensors' shapes.
void InferDimsFromTensors(ModelConfig* config, const std::map<std::string, at::Tensor>& tensors,
                          const std::string& source);

// Builds the network and loads the tensors: the two spellings of the DPT scratch convolutions are
// accepted (either or both), decoder 2 weights are duplicated from decoder 1 when absent (as
// upstream's load_state_dict does); any missing or unexpected tensor is an Error listing the names.
Dust3r BuildModel(const Checkpoint& checkpoint);
Dust3r LoadModel(const std::string& path);

// An architecture with random weights (upstream's init: xavier-uniform linears, unit LayerNorms),
// from a config.json (upstream's default DPT dims unless the config carries "dpt_head_dims").
Dust3r RandomModel(const ModelConfig& config, uint64_t seed = 0);
ModelConfig ReadConfigFile(const std::string& path);

// Upstream train.py's --pretrained (load_state_dict with strict=False): copies into `model` every
// tensor of the checkpoint at `path` whose name and shape match, e.g. a trained backbone into a
// model with another head. Returns the names of the model's tensors left as they were; Error when
// nothing matches (the wrong checkpoint).
std::vector<std::string> LoadMatchingWeights(Dust3r& model, const std::string& path);

// Saves weights as safetensors + config.json in `dir` (atomically), loadable by LoadModel.
void SaveModel(Dust3r& model, const std::string& dir, bool half_precision = false);

// What `test3r inspect` prints: the architecture, modes, stored dtype, parameter counts per part
// and the size of Test3R's deep and shallow prompts of `prompt_length` tokens.
std::string DescribeModel(Dust3r& model, const std::string& dtype, int64_t prompt_length);

}  // namespace test3r::model
