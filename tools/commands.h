#pragma once

#include <CLI/CLI.hpp>

namespace test3r::cli {

// Each adds one subcommand whose callback does the work.
void RegisterInspect(CLI::App& app);
void RegisterInfer(CLI::App& app);
void RegisterBench(CLI::App& app);
void RegisterSampleImages(CLI::App& app);
void RegisterTune(CLI::App& app);
void RegisterReconstruction(CLI::App& app);  // reconstruct, align, bench-scene
void RegisterEvaluation(CLI::App& app);      // synth, metrics, eval
void RegisterTrain(CLI::App& app);
void RegisterDemo(CLI::App& app);

inline void RegisterCommands(CLI::App& app) {
  RegisterInspect(app);
  RegisterInfer(app);
  RegisterBench(app);
  RegisterSampleImages(app);
  RegisterTune(app);
  RegisterReconstruction(app);
  RegisterEvaluation(app);
  RegisterTrain(app);
  RegisterDemo(app);
}

}  // namespace test3r::cli
