// test3r synth: procedural indoor scenes rendered as a posed RGB-D dataset in the 7Scenes layout.

#include <filesystem>
#include <iostream>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/synth/synth.h"
#include "test3r/util/error.h"
#include "test3r/util/format.h"
#include "test3r/util/progress.h"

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
  if (!a.focal_range.empty()) o.focal_min = a.focal_range[0], o.focal_max = a.focal_range[1];
  std::error_code ec;
  fs::create_directories(a.out, ec);
  if (ec || !fs::is_directory(a.out)) Fail("cannot create output directory ", a.out);
  const Stopwatch time;
  ProgressBar bar("synth", o.scenes * o.views);
  synth::WriteDataset(o, a.out, [&](int done, int) { bar.Update(done); });
  bar.Finish();
  std::cout << "wrote " << o.scenes << " scenes x " << o.views << " views (" << o.width << "x"
            << o.height << ", style " << a.style << ", seed " << o.seed << ") to " << a.out
            << " in " << FormatSeconds(time.Seconds()) << "\n"
            << "read it back with: test3r eval --dataset synthetic --root " << a.out << "\n";
}

}  // namespace

void RegisterSynth(CLI::App& app) {
  auto args = std::make_shared<SynthArgs>();
  CLI::App* cmd = app.add_subcommand(
      "synth", "render procedural indoor scenes as a posed RGB-D dataset (7Scenes layout)");
  cmd->add_option("--out", args->out, "output directory")->required();
  AddOptions(*cmd, synth::SynthOptionTable(&args->options));
  AddOptions(*cmd, {{"style", &args->style,
                     "textures and lighting: mixed, pastel (pale, soft) or contrast (saturated, "
                     "high-frequency, hard shadows)"},
                    OptionSpec{"focal-range", &args->focal_range,
                               "MIN,MAX focal length in image widths, drawn per scene (default "
                               "0.7,1.1)"}
                        .NoDefault()
                        .Count(2)
                        .Above(0, 10)});
  cmd->callback([args] { RunSynth(*args); });
}

}  // namespace test3r::cli
