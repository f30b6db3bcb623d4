#pragma once

#include <CLI/CLI.hpp>

namespace test3r::cli {

// Each adds one subcommand whose callback does the work.
void RegisterInspect(CLI::App& app);
void RegisterInfer(CLI::App& app);
void RegisterBench(CLI::App& app);
void RegisterSampleImages(CLI::App& app);
void RegisterTune(CLI::App& app);

inline void RegisterCommands(CLI::App& app) {
  RegisterInspect(app);
  RegisterInfer(app);
  RegisterBench(app);
  RegisterSampleImages(app);
  RegisterTune(app);
}

}  // namespace test3r::cli
