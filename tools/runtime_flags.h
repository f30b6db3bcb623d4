#pragma once

// The flag group every command shares: where the model comes from and where and how it runs.
// Also the map from the library's option names to this CLI's flags, so that a library OptionError
// is reported with the flag the user typed.

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>
#include <vector>

#include "test3r/model/dust3r.h"
#include "test3r/model/runtime.h"

namespace test3r::cli {

// --device, --dtype, --threads
void AddRuntimeFlags(CLI::App& app, model::RuntimeOptions* options, bool with_dtype = true);

// --weights PATH | --random-init CONFIG.json (exactly one)
struct ModelSource {
  std::string weights;
  std::string random_init;
  uint64_t seed = 0;
  // Every file loading the model may read: outputs must not be one of them (CheckNotAnInput).
  std::vector<std::string> Files() const;
};
void AddModelFlags(CLI::App& app, ModelSource* source, bool allow_random = true);
// Loads or builds the model and places it as the runtime options say.
model::Dust3r MakeModel(const ModelSource& source, const model::RuntimeOptions& runtime);

// --size: the network input (0 = the model's own; model::ModelConfig::Input).
void AddSizeFlag(CLI::App& app, int* size);

// `option` (a library name, e.g. "align.niter") is spelled `flag` on `app`.
void MapOption(const CLI::App& app, const std::string& option, const std::string& flag);
// The flag of `option` on the command that ran, or the library name when it has none.
std::string FlagFor(const CLI::App& root, const std::string& option);

}  // namespace test3r::cli
