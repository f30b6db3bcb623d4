// test3r sample-images: two generated photos for a smoke run.

#include <iostream>
#include <memory>

#include "commands.h"
#include "test3r/synth/sample_pair.h"

namespace test3r::cli {

void RegisterSampleImages(CLI::App& app) {
  auto out = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "sample-images", "write two sample photos of a textured plane (for a smoke run)");
  cmd->add_option("--out", *out, "output directory")->required();
  cmd->callback([out] {
    for (const std::string& path : synth::WriteSamplePair(*out)) std::cout << path << "\n";
  });
}

}  // namespace test3r::cli
