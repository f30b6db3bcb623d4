// test3r infer: the network on one image pair; its pointmaps as .npy and a preview cloud.

#include <iostream>
#include <memory>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/exporter/exporter.h"
#include "test3r/recon/inference.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/progress.h"

namespace test3r::cli {
namespace {

struct InferArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  std::vector<std::string> images;
  std::string out;
  int size = 0;
  bool overwrite = false;
};

void RunInfer(const InferArgs& a) {
  if (a.images.size() != 2) Fail("infer takes exactly two images, got ", a.images.size());
  std::vector<std::string> inputs = a.source.Files();
  inputs.insert(inputs.end(), a.images.begin(), a.images.end());
  exporter::CheckPairFolder(a.out, a.overwrite, inputs);
  Stopwatch load_model;
  model::Dust3r net = MakeModel(a.source, a.runtime);
  std::cout << "runtime: " << model::DescribeRuntime(a.runtime) << "\n";
  const auto& c = net->config();
  const double model_seconds = load_model.Seconds();
  const Stopwatch load_images;
  const std::vector<image::Image> im = recon::LoadImages(a.images, recon::NetworkInput(c, a.size));
  const double image_seconds = load_images.Seconds();

  recon::PairStageSeconds stages;
  const model::PairOutput out = recon::InferPair(net, im[0].tensor, im[1].tensor, &stages);
  const Stopwatch export_time;
  const size_t points =
      exporter::ExportPair(out.view1.pts3d[0], out.view1.conf[0], out.view2.pts3d[0],
                           out.view2.conf[0], im[0], im[1], a.out, a.overwrite);
  std::cout << "images: " << im[0].path << " (" << im[0].width << "x" << im[0].height << "), "
            << im[1].path << " (" << im[1].width << "x" << im[1].height << ")\n"
            << "wrote " << a.out << "/pts3d_1.npy, conf_1.npy, pts3d_2.npy, conf_2.npy, "
            << "preview.ply (" << points << " points)\n"
            << FormatStages({{"load model", model_seconds},
                             {"load images", image_seconds},
                             {"encoder", stages.encoder},
                             {"decoder", stages.decoder},
                             {"heads", stages.heads},
                             {"export", export_time.Seconds()}});
}

}  // namespace

void RegisterInfer(CLI::App& app) {
  auto args = std::make_shared<InferArgs>();
  CLI::App* cmd =
      app.add_subcommand("infer", "run the network on one image pair and write its pointmaps");
  AddModelFlags(*cmd, &args->source, &args->runtime);
  cmd->add_option("images", args->images, "IMG1 IMG2")->required()->expected(2);
  cmd->add_option("--out", args->out, "output directory")->required();
  AddOptions(*cmd,
             {model::SizeOption(&args->size),
              {"load-prompts", &args->source.prompts, "Test3R prompts tuned earlier (tune --out)"},
              {"overwrite", &args->overwrite, "replace the outputs of an earlier infer in --out"}});
  cmd->callback([args] { RunInfer(*args); });
}

}  // namespace test3r::cli
