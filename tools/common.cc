#include "common.h"

#include <unistd.h>

#include <cstdio>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "test3r/model/weights.h"
#include "test3r/util/error.h"

namespace test3r::cli {

void AddRuntimeFlags(CLI::App& app, model::RuntimeOptions* o) {
  app.add_option("--device", o->device, "cpu or cuda")->capture_default_str();
  app.add_option("--dtype", o->dtype, "fp32, bf16 or fp16 (fp16: CUDA only) for the transformer")
      ->capture_default_str();
  app.add_option("--threads", o->threads, "LibTorch intra-op threads (0 = all cores)")
      ->capture_default_str();
}

void AddModelFlags(CLI::App& app, ModelSource* s, bool allow_random) {
  auto* w = app.add_option(
      "--weights", s->weights,
      "model directory (model.safetensors + config.json), .safetensors file, or official .pth");
  if (allow_random) {
    auto* r = app.add_option("--random-init", s->random_init,
                             "build this config.json architecture with random weights");
    app.add_option("--init-seed", s->seed, "seed of --random-init")->capture_default_str();
    w->excludes(r);
  } else {
    w->required();
  }
}

model::Dust3r MakeModel(const ModelSource& s) {
  if (!s.weights.empty()) return model::LoadModel(s.weights);
  if (!s.random_init.empty())
    return model::RandomModel(model::ReadConfigFile(s.random_init), s.seed);
  Fail("give --weights PATH or --random-init CONFIG.json");
}

void StageTimer::Start(const std::string& stage) {
  Stop();
  current_ = stage;
  start_ = std::chrono::steady_clock::now();
}

void StageTimer::Stop() {
  if (current_.empty()) return;
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  bool found = false;
  for (auto& [name, total] : stages_) {
    if (name == current_) {
      total += s;
      found = true;
    }
  }
  if (!found) stages_.emplace_back(current_, s);
  current_.clear();
}

double StageTimer::Seconds(const std::string& stage) const {
  for (const auto& [name, total] : stages_) {
    if (name == stage) return total;
  }
  return 0.0;
}

void StageTimer::Print() const {
  double sum = 0;
  for (const auto& [name, s] : stages_) {
    std::cout << "  " << std::left << std::setw(14) << name << std::right << std::setw(10)
              << FormatSeconds(s) << "\n";
    sum += s;
  }
  std::cout << "  " << std::left << std::setw(14) << "total" << std::right << std::setw(10)
            << FormatSeconds(sum) << "\n";
}

void LoadPromptsInto(model::Dust3r& net, const std::string& path) {
  if (path.empty()) return;
  const auto& c = net->config();
  net->set_prompts(model::LoadPrompts(path, c.enc_depth, c.enc_embed_dim));
}

std::string FormatSeconds(double s) {
  std::ostringstream o;
  if (s < 1.0)
    o << std::fixed << std::setprecision(1) << s * 1e3 << " ms";
  else
    o << std::fixed << std::setprecision(2) << s << " s";
  return o.str();
}

ProgressBar::ProgressBar(std::string label, int total)
    : label_(std::move(label)), total_(total), tty_(::isatty(STDERR_FILENO)) {}

void ProgressBar::Update(int done, const std::string& suffix) {
  if (!tty_ && done != total_) return;  // logs get the final line only
  const int width = 30;
  const int filled = total_ > 0 ? width * done / total_ : width;
  std::ostringstream line;
  line << "\r" << label_ << " [" << std::string(filled, '#') << std::string(width - filled, '.')
       << "] " << done << "/" << total_;
  if (!suffix.empty()) line << " " << suffix;
  std::cerr << line.str() << "\033[K" << std::flush;
}

void ProgressBar::Finish(const std::string& suffix) {
  Update(total_, suffix);
  std::cerr << "\n";
}

}  // namespace test3r::cli
