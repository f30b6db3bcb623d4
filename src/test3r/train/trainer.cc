#include "test3r/train/trainer.h"

#include <torch/torch.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "test3r/io/json.h"
#include "test3r/model/runtime.h"
#include "test3r/model/weights.h"
#include "test3r/train/loss.h"
#include "test3r/util/error.h"
#include "test3r/util/format.h"
#include "test3r/util/fs.h"
#include "test3r/util/memory.h"
#include "test3r/util/progress.h"

namespace fs = std::filesystem;

namespace test3r::train {
namespace {

constexpr const char* kStateFile = "trainer_state.json";
constexpr const char* kOptimizerFile = "optimizer.pt";
constexpr int64_t kMaxSteps = 10000000;
constexpr const char* kLossCsv = "loss.csv";

std::string LossCsv(const std::vector<StepLog>& log) {
  std::ostringstream out;
  out.precision(9);
  out << "step,lr,loss,regr1,regr2,seconds\n";
  for (const auto& s : log) {
    out << s.step << ',' << s.lr << ',' << s.loss << ',' << s.regr1 << ',' << s.regr2 << ','
        << s.seconds << '\n';
  }
  return out.str();
}

// Upstream's param_groups_weight_decay: no decay for biases and other 1-D tensors (norms).
torch::optim::AdamW MakeOptimizer(model::Dust3r& model, const TrainOptions& o) {
  std::vector<at::Tensor> decay, no_decay;
  for (const auto& p : model->named_parameters(true)) {
    if (!p.value().requires_grad()) continue;
    const std::string& name = p.key();
    const bool is_bias = name.size() >= 5 && name.compare(name.size() - 5, 5, ".bias") == 0;
    (p.value().dim() <= 1 || is_bias ? no_decay : decay).push_back(p.value());
  }
  auto options = [&](double wd) {
    return std::make_unique<torch::optim::AdamWOptions>(
        torch::optim::AdamWOptions(o.lr).betas({o.beta1, o.beta2}).weight_decay(wd));
  };
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(decay, options(o.weight_decay));
  groups.emplace_back(no_decay, options(0.0));
  return torch::optim::AdamW(groups, torch::optim::AdamWOptions(o.lr));
}

// A checkpoint is one folder, checkpoint-<step>/, written under a temporary name and renamed into
// place: a kill at any moment leaves either the whole folder or none of it, never weights of one
// step beside the optimiser of another. Resume reads only these folders.
constexpr const char* kCheckpointPrefix = "checkpoint-";

std::string CheckpointName(int step) {
  char name[32];
  std::snprintf(name, sizeof(name), "%s%08d", kCheckpointPrefix, step);
  return name;
}

// The step of a complete checkpoint folder's name, or -1 (other files, temporary folders).
int CheckpointStep(const fs::path& entry) {
  const std::string name = entry.filename().string();
  const size_t prefix = std::strlen(kCheckpointPrefix);
  if (name.size() != prefix + 8 || name.compare(0, prefix, kCheckpointPrefix) != 0) return -1;
  int step = 0;
  for (size_t i = prefix; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9') return -1;
    step = step * 10 + (name[i] - '0');
  }
  return step;
}

// Removes every checkpoint folder but `keep` (older steps, or temporary folders of a killed save).
void RemoveCheckpointsExcept(const fs::path& out_dir, const std::string& keep) {
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(out_dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(kCheckpointPrefix, 0) == 0 && name != keep && entry.is_directory(ec))
      fs::remove_all(entry.path(), ec);
  }
}

// The newest complete checkpoint folder in out_dir, or an empty path.
fs::path LatestCheckpoint(const fs::path& out_dir) {
  fs::path latest;
  int latest_step = -1;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(out_dir, ec)) {
    const int step = entry.is_directory(ec) ? CheckpointStep(entry.path()) : -1;
    if (step > latest_step) latest_step = step, latest = entry.path();
  }
  return latest;
}

void SaveCheckpoint(model::Dust3r& model, torch::optim::AdamW& optimizer, int step,
                    const std::mt19937_64& rng, const std::vector<StepLog>& log,
                    const TrainOptions& o, bool half) {
  const fs::path out(o.out_dir);
  const std::string name = CheckpointName(step);
  const fs::path staging = out / (name + ".tmp" + std::to_string(::getpid()));
  std::error_code ec;
  fs::remove_all(staging, ec);
  // The resume state: float32 weights (exact), optimiser, step and sampler state, the loss log.
  model::SaveModel(model, staging.string(), /*half_precision=*/false);
  WriteFileAtomic((staging / kOptimizerFile).string(),
                  [&](const std::string& tmp) { torch::save(optimizer, tmp); });
  std::ostringstream rng_state;
  rng_state << rng;
  nlohmann::json state = {{"step", step},     {"rng", rng_state.str()},
                          {"steps", o.steps}, {"batch", o.batch},
                          {"lr", o.lr},       {"seed", o.seed}};
  WriteFileAtomic((staging / kStateFile).string(), state.dump(2) + "\n");
  const std::string loss_csv = LossCsv(log);
  WriteFileAtomic((staging / kLossCsv).string(), loss_csv);
  // What `--weights OUT` loads, written before the checkpoint is committed, so that a committed
  // checkpoint always has them beside it (a kill before the commit replays the same steps).
  model::SaveModel(model, o.out_dir, half);
  WriteFileAtomic((out / kLossCsv).string(), loss_csv);
  WriteFileAtomic((out / "loss.png").string(), PlotLossPng(log));
  fs::rename(staging, out / name, ec);  // the commit point
  if (ec) Fail("cannot write checkpoint ", (out / name).string(), ": ", ec.message());
  RemoveCheckpointsExcept(out, name);
}

}  // namespace

double TrainOptions::LearningRate(int step) const {
  if (step < warmup_steps) return lr * (step + 1) / warmup_steps;
  const double span = std::max(1, steps - warmup_steps);
  const double t = std::min(1.0, (step - warmup_steps) / span);
  return min_lr + (lr - min_lr) * 0.5 * (1.0 + std::cos(M_PI * t));
}

std::vector<StepLog> ReadLossCsv(const std::string& path) {
  std::istringstream in(ReadFile(path));
  std::string line;
  std::vector<StepLog> log;
  std::getline(in, line);
  if (line.rfind("step,lr,loss", 0) != 0) Fail(path, ": not a loss.csv (header ", line, ")");
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    StepLog s;
    char c1, c2, c3, c4, c5;
    std::istringstream row(line);
    if (!(row >> s.step >> c1 >> s.lr >> c2 >> s.loss >> c3 >> s.regr1 >> c4 >> s.regr2 >> c5 >>
          s.seconds)) {
      Fail(path, ": bad row '", line, "'");
    }
    log.push_back(s);
  }
  return log;
}

TrainResult Train(model::Dust3r& model, const PairSampler& data, const TrainOptions& o, bool resume,
                  const TrainProgress& progress) {
  CheckRangesOf(o, TrainOptionTable);
  if (o.out_dir.empty()) Fail("train: no output directory");
  if (o.compute_dtype != "fp32" && o.compute_dtype != "bf16")
    FailOption("dtype", o.compute_dtype,
               "train computes in fp32 or bf16 (fp16 would need loss scaling)");
  for (const auto& p : model->parameters())
    if (p.scalar_type() != torch::kFloat32)
      Fail(
          "train: the model's weights must be float32 (the master copy); pass the compute dtype "
          "as compute_dtype");
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec) Fail("cannot create directory ", o.out_dir, ": ", ec.message());

  torch::AutoGradMode grad_mode(true);  // also under a caller's NoGradGuard
  TuneMallocForTensorLoops();           // the same large blocks are reallocated every step
  const torch::Device device = model::ModelDevice(model);
  for (auto& p : model->parameters()) p.set_requires_grad(true);
  model->train();
  torch::optim::AdamW optimizer = MakeOptimizer(model, o);
  std::mt19937_64 rng(o.seed);
  TrainResult result;
  std::vector<StepLog> log;
  if (resume) {
    const fs::path dir = LatestCheckpoint(o.out_dir);
    if (dir.empty()) {
      if (fs::exists(fs::path(o.out_dir) / kStateFile))
        Fail(o.out_dir, ": its ", kStateFile,
             " is from a build before whole-folder checkpoints and cannot be checked whole; "
             "continue from its weights with --init ",
             o.out_dir);
      Fail(o.out_dir, ": no ", kCheckpointPrefix, "<step> folder to resume from");
    }
    RemoveCheckpointsExcept(o.out_dir, dir.filename().string());  // a killed save's leftovers
    model::Dust3r saved = model::LoadModel(dir.string());
    {
      torch::NoGradGuard no_grad;
      auto target = model->named_parameters(true);
      for (const auto& p : saved->named_parameters(true)) {
        target[p.key()].copy_(p.value().to(target[p.key()].options()));
      }
    }
    const std::string optimizer_file = (dir / kOptimizerFile).string();
    try {
      torch::load(optimizer, optimizer_file);
    } catch (const c10::Error&) {  // LibTorch's text names its zip reader, not the file
      Fail(optimizer_file,
           ": not a complete optimizer checkpoint (cut short or damaged); train "
           "again without --resume");
    }
    const std::string state_file = (dir / kStateFile).string();
    const nlohmann::json state = io::ReadJsonFile(state_file);
    const nlohmann::json& step = state.contains("step") ? state["step"] : nlohmann::json();
    if (!step.is_number_integer() || step.get<int64_t>() < 0 || step.get<int64_t>() > kMaxSteps)
      Fail(state_file, ": step ", step.dump(), " is not an integer in [0, ", kMaxSteps, "]");
    result.first_step = step.get<int>();
    if (result.first_step != CheckpointStep(dir))
      Fail(state_file, ": step ", result.first_step, " does not match its folder ",
           dir.filename().string());
    if (!state.contains("rng") || !state["rng"].is_string())
      Fail(state_file, ": no random generator state (\"rng\")");
    std::istringstream rng_state(state["rng"].get<std::string>());
    rng_state >> rng;
    if (!rng_state) Fail(state_file, ": the random generator state (\"rng\") is damaged");
    log = ReadLossCsv((dir / kLossCsv).string());
    if (log.size() != static_cast<size_t>(result.first_step))
      Fail((dir / kLossCsv).string(), ": ", log.size(), " rows for a checkpoint of step ",
           result.first_step);
  }

  if (result.first_step >= o.steps) {
    Fail(o.out_dir, ": already trained for ", result.first_step, " steps (steps ", o.steps, ")");
  }
  // Mixed precision: `work` runs forward and backward in bf16 (heads in float32, as in
  // inference); `model` keeps the float32 master weights the optimiser updates.
  model::Dust3r work = model;
  std::vector<std::pair<at::Tensor, at::Tensor>> master_and_work;
  if (o.compute_dtype == "bf16") {
    work = model::RandomModel(model->config());
    model::RuntimeOptions placement;
    placement.device = device.str();
    placement.dtype = "bf16";
    model::PlaceModel(work, placement);
    auto working = work->named_parameters(true);
    for (const auto& p : model->named_parameters(true))
      master_and_work.emplace_back(p.value(), working[p.key()]);
  }
  auto refresh_work = [&] {  // the working copy takes the master weights (cast to bf16)
    torch::NoGradGuard no_grad;
    for (auto& [master, copy] : master_and_work) copy.copy_(master);
  };
  refresh_work();
  for (auto& p : work->parameters()) p.set_requires_grad(true);
  work->train();

  const auto start = std::chrono::steady_clock::now();
  for (int step = result.first_step; step < o.steps; ++step) {
    const double lr = o.LearningRate(step);
    for (auto& group : optimizer.param_groups()) {
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
    }
    PairBatch batch = data.Sample(o.batch, rng);
    const model::PairOutput out = work->forward(batch.image1.to(device), batch.image2.to(device));
    const PairLossTerms loss = ConfRegr3dLoss(
        out.view1.pts3d, out.view1.conf, out.view2.pts3d, out.view2.conf, batch.gt_pts1.to(device),
        batch.gt_pts2.to(device), batch.valid1.to(device), batch.valid2.to(device), o.alpha);
    optimizer.zero_grad();
    if (!master_and_work.empty()) work->zero_grad();
    loss.total.backward();
    for (auto& [master, copy] : master_and_work)
      if (copy.grad().defined()) master.mutable_grad() = copy.grad().to(torch::kFloat32);
    StepLog entry;
    entry.step = step + 1;
    entry.lr = lr;
    entry.loss = loss.total.item<double>();
    if (!std::isfinite(entry.loss)) {
      Fail("training diverged at step ", entry.step, " (loss ", entry.loss,
           "); lower the learning rate");
    }
    optimizer.step();
    refresh_work();
    entry.regr1 = loss.regr1;
    entry.regr2 = loss.regr2;
    entry.seconds = SecondsSince(start);
    log.push_back(entry);
    result.log.push_back(entry);
    if (progress) progress(entry, o.steps);
    const bool last = step + 1 == o.steps;
    if (last || (o.save_every > 0 && (step + 1) % o.save_every == 0)) {
      SaveCheckpoint(model, optimizer, step + 1, rng, log, o, last && o.half_precision);
    }
  }
  model->eval();
  for (auto& p : model->parameters()) p.set_requires_grad(false);
  return result;
}

std::string PlotLossPng(const std::vector<StepLog>& log) {
  const int width = 800, height = 400, left = 70, right = 20, top = 20, bottom = 50;
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  std::vector<double> smooth(log.size());
  double running = 0;
  for (size_t i = 0; i < log.size(); ++i) {
    running += log[i].loss - (i >= 50 ? log[i - 50].loss : 0.0);
    smooth[i] = running / std::min<size_t>(i + 1, 50);
  }
  // Linear axis: the confidence term makes the loss negative once predictions are confident.
  double lo = 1e30, hi = -1e30;
  for (size_t i = 0; i < log.size(); ++i) {
    lo = std::min(lo, std::min(smooth[i], log[i].loss));
    hi = std::max(hi, smooth[i]);
  }
  if (log.empty()) lo = 0, hi = 1;
  if (hi <= lo) hi = lo + 1;
  const int last_step = log.empty() ? 1 : log.back().step;
  auto to_px = [&](int step, double v) {
    const double x = left + (width - left - right) * static_cast<double>(step) / last_step;
    const double clamped = std::min(hi, std::max(lo, v));
    const double y = top + (height - top - bottom) * (hi - clamped) / (hi - lo);
    return cv::Point(static_cast<int>(x), static_cast<int>(y));
  };
  cv::rectangle(img, {left, top}, {width - right, height - bottom}, cv::Scalar(0, 0, 0), 1);
  for (int k = 0; k <= 4; ++k) {
    const double v = lo + (hi - lo) * k / 4;
    const cv::Point p = to_px(0, v);
    char label[32];
    std::snprintf(label, sizeof(label), "%.3f", v);
    cv::putText(img, label, {4, p.y + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0));
    cv::line(img, {left, p.y}, {width - right, p.y}, cv::Scalar(220, 220, 220), 1);
  }
  for (size_t i = 1; i < log.size(); ++i) {
    cv::line(img, to_px(log[i - 1].step, log[i - 1].loss), to_px(log[i].step, log[i].loss),
             cv::Scalar(235, 200, 170), 1);
  }
  for (size_t i = 1; i < log.size(); ++i) {
    cv::line(img, to_px(log[i - 1].step, smooth[i - 1]), to_px(log[i].step, smooth[i]),
             cv::Scalar(150, 60, 0), 2, cv::LINE_AA);
  }
  char caption[96];
  std::snprintf(caption, sizeof(caption), "training loss (ConfLoss), steps 1..%d", last_step);
  cv::putText(img, caption, {left, height - 18}, cv::FONT_HERSHEY_SIMPLEX, 0.5,
              cv::Scalar(0, 0, 0));
  std::vector<uchar> png;
  cv::imencode(".png", img, png);
  return std::string(png.begin(), png.end());
}

OptionTable TrainOptionTable(TrainOptions* o) {
  return {
      OptionSpec{"out", &o->out_dir, "output directory (weights, loss.csv, loss.png)"}.Required(),
      OptionSpec{"steps", &o->steps, "optimiser steps"}.Range(1, kMaxSteps),
      OptionSpec{"batch", &o->batch, "pairs per step"}.Range(1, 4096),
      OptionSpec{"lr", &o->lr, "peak learning rate"}.Above(0, 1),
      OptionSpec{"min-lr", &o->min_lr, "final learning rate of the cosine"}.Range(0, 1),
      OptionSpec{"warmup", &o->warmup_steps, "linear warm-up steps"}.Range(0, 10000000),
      OptionSpec{"weight-decay", &o->weight_decay, "AdamW weight decay (matrices only)"}.Range(0,
                                                                                               10),
      OptionSpec{"alpha", &o->alpha, "ConfLoss alpha"}.Above(0, 100),
      OptionSpec{"seed", &o->seed, "pair-sampling seed"}.AnyValue(),
      OptionSpec{"save-every", &o->save_every, "steps between checkpoints (0 = only at the end)"}
          .Range(0, 10000000),
      {"half", &o->half_precision, "store the final weights as float16"}};
}

std::string DescribeTraining(const TrainResult& r, const TrainOptions& o) {
  double tail = 0;
  const size_t n = std::min<size_t>(100, r.log.size());
  for (size_t i = r.log.size() - n; i < r.log.size(); ++i) tail += r.log[i].loss;
  std::ostringstream s;
  s << "trained steps " << r.first_step + 1 << ".." << o.steps << " in "
    << FormatSeconds(r.log.empty() ? 0 : r.log.back().seconds) << "; mean loss of the last " << n
    << " steps " << (n > 0 ? tail / n : 0) << "\nwrote " << o.out_dir
    << "/{model.safetensors,config.json,loss.csv,loss.png}\n";
  return s.str();
}

}  // namespace test3r::train
