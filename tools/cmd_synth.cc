// test3r synth: procedural indoor scenes rendered as a posed RGB-D dataset in the 7Scenes layout.

#include <chrono>
#include <filesystem>
#include <iostream>

#include "commands.h"
#include "output.h"
#include "test3r/synth/synth.h"
#include "test3r/util/error.h"

namespace fs = std::filesystem;

namespace test3r::cli {

namespace {

struct SynthArgs {
  synth::SynthOptions options;
  std::string out;
  std::string style = "mixed";
  std::vector<double> focal_range;
};

void RunSynth(SynthArgs& a) {
  synth::SynthOptions& o = a.options;
  o.style = synth::ParseStyle(a.style);
  if (!a.focal_range.empty()) {
    if (a.focal_range.size() != 2) Fail("--focal-range takes two numbers: MIN,MAX");
    o.focal_min = a.focal_range[0];
    o.focal_max = a.focal_range[1];
  }
  std::error_code ec;
  fs::create_directories(a.out, ec);
  if (ec || !fs::is_directory(a.out)) Fail("cannot create output directory ", a.out);
  const auto start = std::chrono::steady_clock::now();
  ProgressBar bar("synth", o.scenes * o.views);
  synth::WriteDataset(o, a.out, [&](int done, int) { bar.Update(done); });
  bar.Finish();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::cout << "wrote " << o.scenes << " scenes x " << o.views << " views (" << o.width << "x"
            << o.height << ", style " << a.style << ", seed " << o.seed << ") to " << a.out
            << " in " << FormatSeconds(s) << "\n"
            << "read it back with: test3r eval --dataset synthetic --root " << a.out << "\n";
}

}  // namespace

void RegisterSynth(CLI::App& app) {
  auto args = std::make_shared<SynthArgs>();
  synth::SynthOptions& o = args->options;
  CLI::App* cmd = app.add_subcommand(
      "synth", "render procedural indoor scenes as a posed RGB-D dataset (7Scenes layout)");
  cmd->add_option("--out", args->out, "output directory")->required();
  cmd->add_option("--scenes", o.scenes, "number of scenes")->capture_default_str();
  cmd->add_option("--views", o.views, "views per scene")->capture_default_str();
  cmd->add_option("--seed", o.seed, "random seed (same seed, same files)")->capture_default_str();
  cmd->add_option("--style", args->style,
                  "textures and lighting: mixed, pastel (pale, soft) or contrast (saturated, "
                  "high-frequency, hard shadows)")
      ->capture_default_str();
  cmd->add_option("--width", o.width, "image width")->capture_default_str();
  cmd->add_option("--height", o.height, "image height")->capture_default_str();
  cmd->add_option("--focal-range", args->focal_range,
                  "MIN,MAX focal length in image widths, drawn per scene (default 0.7,1.1)")
      ->delimiter(',')
      ->expected(2);
  cmd->add_option("--antialias", o.antialias, "RGB samples per pixel along each axis")
      ->capture_default_str();
  cmd->add_option("--threads", o.threads, "rendering threads (0 = all cores)")
      ->capture_default_str();
  cmd->callback([args] { RunSynth(*args); });
}

}  // namespace test3r::cli
