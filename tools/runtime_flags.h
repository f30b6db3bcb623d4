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
#include "test3r/util/options.h"

namespace test3r::cli {

// Registers a library option table: --name (--<prefix>name for the prefixable ones), switches for
// bool targets, comma lists for vectors, defaults shown; maps each key to its flag (MapOption).
void AddOptions(CLI::App& app, const OptionTable& table, const std::string& prefix = "");

using model::MakeModel;
using model::ModelSource;

// --weights PATH | --random-init CONFIG.json (exactly one)
// With `runtime`, also its options (model::RuntimeOptionTable).
void AddModelFlags(CLI::App& app, ModelSource* source, model::RuntimeOptions* runtime = nullptr);

// `option` (a library name, e.g. "align.niter") is spelled `flag` on `app`.
void MapOption(const CLI::App& app, const std::string& option, const std::string& flag);
// The flag of `option` on the command that ran, or the library name when it has none.
std::string FlagFor(const CLI::App& root, const std::string& option);

}  // namespace test3r::cli
