#pragma once

// The Test3R flag group of tune, reconstruct, eval and demo, and how a tuning run is shown.

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "output.h"
#include "test3r/ttt/tuner.h"

namespace test3r::cli {

struct TuneFlags {
  ttt::TuneOptions options;
  bool shallow = false;
  std::string order = "paper";
  std::string loss = "l1";
  ttt::TuneOptions Resolve() const;  // with the variant and order parsed
};
// prefix goes in front of the names that other commands also use (lr, epochs, accum, seed):
// reconstruct and eval register --ttt-lr etc. next to the alignment's --lr.
void AddTuneFlags(CLI::App& app, TuneFlags* flags, const std::string& prefix = "");

// A progress callback drawing "test-time training [###...] 3/12 loss 0.0123" into *bar.
ttt::TuneProgress TuningProgress(std::optional<ProgressBar>* bar, const std::string& label = "");
// The per-epoch losses and the consistency before and after.
void PrintTuning(const ttt::TuneResult& result, const ttt::TuneOptions& options);

}  // namespace test3r::cli
