#include <torch/torch.h>

#include <filesystem>
#include <iostream>

#include "commands.h"
#include "common.h"
#include "test3r/image/image.h"
#include "test3r/io/npy.h"
#include "test3r/io/ply.h"
#include "test3r/util/error.h"

namespace fs = std::filesystem;

namespace test3r::cli {

namespace {

struct InferArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  std::vector<std::string> images;
  std::string out;
  int size = 512;
  std::string load_prompts;
};

void AppendPoints(const at::Tensor& pts, const at::Tensor& conf, const at::Tensor& rgb,
                  io::PointCloud* cloud) {
  at::Tensor p = pts.to(torch::kCPU, torch::kFloat32).reshape({-1, 3}).contiguous();
  at::Tensor c = conf.to(torch::kCPU, torch::kFloat32).reshape({-1}).contiguous();
  at::Tensor colour = rgb.reshape({-1, 3}).contiguous();
  cloud->xyz.insert(cloud->xyz.end(), p.data_ptr<float>(), p.data_ptr<float>() + p.numel());
  cloud->confidence.insert(cloud->confidence.end(), c.data_ptr<float>(),
                           c.data_ptr<float>() + c.numel());
  cloud->rgb.insert(cloud->rgb.end(), colour.data_ptr<uint8_t>(),
                    colour.data_ptr<uint8_t>() + colour.numel());
}

void RunInfer(const InferArgs& a) {
  if (a.images.size() != 2) Fail("infer takes exactly two images, got ", a.images.size());
  if (a.size != 512 && a.size != 224) Fail("--size ", a.size, ": expected 512 or 224");
  model::ApplyThreads(a.runtime);
  const c10::Device device = model::ResolveDevice(a.runtime);
  model::ResolveDtype(a.runtime);
  std::error_code ec;
  fs::create_directories(a.out, ec);
  if (ec || !fs::is_directory(a.out)) Fail("cannot create output directory ", a.out);

  StageTimer timer;
  timer.Start("load model");
  model::Dust3r net = MakeModel(a.source);
  model::PlaceModel(net, a.runtime);
  LoadPromptsInto(net, a.load_prompts);
  timer.Start("load images");
  image::Image im1 = image::LoadImage(a.images[0], a.size);
  image::Image im2 = image::LoadImage(a.images[1], a.size);
  torch::NoGradGuard no_grad;
  at::Tensor x1 = im1.tensor.to(device), x2 = im2.tensor.to(device);

  timer.Start("encoder");
  model::Encoded e1, e2;
  if (x1.sizes() == x2.sizes()) {  // one batch of two, as upstream
    model::Encoded both = net->encode(torch::cat({x1, x2}));
    e1 = {both.tokens.slice(0, 0, 1), both.positions.slice(0, 0, 1), both.height, both.width, {}};
    e2 = {both.tokens.slice(0, 1), both.positions.slice(0, 1), both.height, both.width, {}};
  } else {
    e1 = net->encode(x1);
    e2 = net->encode(x2);
  }
  timer.Start("decoder");
  model::Decoded d = net->decode(e1, e2);
  timer.Start("heads");
  model::HeadOutput h1 = net->head(1, d.view1, e1.height, e1.width);
  model::HeadOutput h2 = net->head(2, d.view2, e2.height, e2.width);
  if (device.is_cuda()) torch::cuda::synchronize();

  timer.Start("export");
  const fs::path out(a.out);
  io::SaveNpy((out / "pts3d_1.npy").string(), h1.pts3d[0].to(torch::kFloat32));
  io::SaveNpy((out / "conf_1.npy").string(), h1.conf[0].to(torch::kFloat32));
  io::SaveNpy((out / "pts3d_2.npy").string(), h2.pts3d[0].to(torch::kFloat32));
  io::SaveNpy((out / "conf_2.npy").string(), h2.conf[0].to(torch::kFloat32));
  io::PointCloud cloud;
  AppendPoints(h1.pts3d[0], h1.conf[0], im1.rgb, &cloud);
  AppendPoints(h2.pts3d[0], h2.conf[0], im2.rgb, &cloud);
  io::WritePly((out / "preview.ply").string(), cloud);
  timer.Stop();

  std::cout << "images: " << im1.path << " (" << im1.width << "x" << im1.height << "), " << im2.path
            << " (" << im2.width << "x" << im2.height << ")\n"
            << "wrote " << (out / "pts3d_1.npy").string()
            << ", conf_1.npy, pts3d_2.npy, conf_2.npy, preview.ply (" << cloud.size()
            << " points)\n"
            << "time per stage:\n";
  timer.Print();
}

}  // namespace

void RegisterInfer(CLI::App& app) {
  auto args = std::make_shared<InferArgs>();
  CLI::App* cmd =
      app.add_subcommand("infer", "run the network on one image pair and write its pointmaps");
  AddModelFlags(*cmd, &args->source);
  AddRuntimeFlags(*cmd, &args->runtime);
  cmd->add_option("images", args->images, "IMG1 IMG2")->required()->expected(2);
  cmd->add_option("--out", args->out, "output directory")->required();
  cmd->add_option("--size", args->size, "512 (long side) or 224 (short side, square crop)")
      ->capture_default_str();
  cmd->add_option("--load-prompts", args->load_prompts,
                  "Test3R prompts tuned earlier (tune --out)");
  cmd->callback([args] { RunInfer(*args); });
}

}  // namespace test3r::cli
