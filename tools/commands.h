#pragma once

#include <CLI/CLI.hpp>

namespace test3r::cli {

// One subcommand each, defined in cmd_<name>.cc; its callback does the work.
void RegisterInspect(CLI::App& app);
void RegisterInfer(CLI::App& app);
void RegisterBench(CLI::App& app);
void RegisterSampleImages(CLI::App& app);
void RegisterTune(CLI::App& app);
void RegisterReconstruct(CLI::App& app);
void RegisterAlign(CLI::App& app);
void RegisterBenchScene(CLI::App& app);
void RegisterSynth(CLI::App& app);
void RegisterMetrics(CLI::App& app);
void RegisterEval(CLI::App& app);
void RegisterEvalMerge(CLI::App& app);
void RegisterTrain(CLI::App& app);
void RegisterDemo(CLI::App& app);
void RegisterView(CLI::App& app);
void RegisterConvert(CLI::App& app);

inline void RegisterCommands(CLI::App& app) {
  for (auto* add : {RegisterInspect, RegisterInfer, RegisterBench, RegisterSampleImages,
                    RegisterTune, RegisterReconstruct, RegisterAlign, RegisterBenchScene,
                    RegisterSynth, RegisterMetrics, RegisterEval, RegisterEvalMerge, RegisterTrain,
                    RegisterDemo, RegisterView, RegisterConvert})
    add(app);
}

}  // namespace test3r::cli
