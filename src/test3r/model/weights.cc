#include "test3r/model/weights.h"

#include <torch/torch.h>

#include <filesystem>
#include <iomanip>
#include <regex>
#include <set>
#include <sstream>

#include "test3r/io/json.h"
#include "test3r/io/pth.h"
#include "test3r/io/python_literal.h"
#include "test3r/io/safetensors.h"
#include "test3r/util/error.h"
#include "test3r/util/finite.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::model {

namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string DTypeSummary(const std::map<std::string, at::Tensor>& tensors) {
  std::set<std::string> names;
  for (const auto& [name, t] : tensors) {
    switch (t.scalar_type()) {
      case torch::kFloat32:
        names.insert("F32");
        break;
      case torch::kFloat16:
        names.insert("F16");
        break;
      case torch::kBFloat16:
        names.insert("BF16");
        break;
      default:
        names.insert(std::string(c10::toString(t.scalar_type())));
    }
  }
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : "+") + n;
  return out;
}

std::string JoinNames(const std::vector<std::string>& names, size_t limit = 12) {
  std::ostringstream s;
  for (size_t i = 0; i < names.size() && i < limit; ++i) s << (i ? ", " : "") << names[i];
  if (names.size() > limit) s << ", ... (" << names.size() << " in all)";
  return s.str();
}

// The DPT scratch convolutions' second spelling, scratch.layer_rn.{k-1}, mapped to layer{k}_rn.
const std::regex kLayerRnAlias(R"((.*\.dpt\.scratch\.)layer_rn\.([0-3])\.weight)");

}  // namespace

ModelConfig ReadConfigFile(const std::string& path) {
  const nlohmann::json j = io::ReadJsonFile(path);
  ModelConfig c = ModelConfig::FromJson(j, path);
  // Optional test3r extension for random initialisation: real configs never carry it and loading
  // always takes the dims from the tensor shapes.
  if (j.contains("dpt_head_dims")) {
    const auto& d = j["dpt_head_dims"];
    try {
      c.dpt.feature_dim = d.value("feature_dim", c.dpt.feature_dim);
      c.dpt.last_dim = d.value("last_dim", c.dpt.last_dim);
      if (d.contains("layer_dims")) c.dpt.layer_dims = d["layer_dims"].get<std::array<int, 4>>();
    } catch (const std::exception&) {
      Fail(path, ": invalid dpt_head_dims ", d.dump());
    }
  }
  return c;
}

void InferDimsFromTensors(ModelConfig* c, const std::map<std::string, at::Tensor>& tensors,
                          const std::string& source) {
  if (!c->is_dpt()) return;
  auto shape_of = [&](const std::string& name) -> at::IntArrayRef {
    auto it = tensors.find(name);
    if (it == tensors.end()) {
      // The alias spelling may be the only one present.
      std::smatch m;
      static const std::regex canonical(R"((.*\.dpt\.scratch\.)layer([1-4])_rn\.weight)");
      if (std::regex_match(name, m, canonical)) {
        it = tensors.find(m[1].str() + "layer_rn." + std::to_string(std::stoi(m[2].str()) - 1) +
                          ".weight");
      }
    }
    if (it == tensors.end())
      Fail(source, ": missing tensor '", name, "' (needed to infer the DPT head dims)");
    return it->second.sizes();
  };
  const std::string p = "downstream_head1.dpt.";
  c->dpt.feature_dim = static_cast<int>(shape_of(p + "scratch.layer1_rn.weight")[0]);
  c->dpt.last_dim = static_cast<int>(shape_of(p + "head.2.weight")[0]);
  for (int k = 0; k < 4; ++k) {
    auto s = shape_of(p + "act_postprocess." + std::to_string(k) + ".0.weight");
    c->dpt.layer_dims[k] = static_cast<int>(s[0]);
    if (s[1] != c->dpt.dim_tokens[k]) {
      Fail(source, ": tensor '", p, "act_postprocess.", k, ".0.weight' takes ", s[1],
           " channels but the config gives ", c->dpt.dim_tokens[k], "-d tokens at hook ",
           c->dpt.hooks[k]);
    }
  }
  if (c->local_feat_dim > 0) {
    auto it = tensors.find("downstream_head1.head_local_features.fc1.weight");
    if (it != tensors.end()) {
      const int64_t idim = c->enc_embed_dim + c->dec_embed_dim;
      c->hidden_dim_factor = static_cast<int>(it->second.size(0) / idim);
    }
  }
}

Checkpoint ReadCheckpoint(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) Fail("weights not found: ", path);
  Checkpoint ck;
  if (fs::is_directory(path, ec)) {
    ck.weights_path = (fs::path(path) / "model.safetensors").string();
    ck.config_path = (fs::path(path) / "config.json").string();
    if (!fs::exists(ck.weights_path, ec)) Fail(path, ": directory has no model.safetensors");
  } else if (EndsWith(path, ".safetensors")) {
    ck.weights_path = path;
    ck.config_path = (fs::path(path).parent_path() / "config.json").string();
  } else if (EndsWith(path, ".pth") || EndsWith(path, ".pt")) {
    io::PthCheckpoint pth = io::LoadPth(path);
    if (pth.model_string.empty())
      Fail(path, ": checkpoint has no args.model string to read the architecture from");
    ck.weights_path = path;
    ck.config_path = path;
    ck.config = ModelConfig::FromJson(ModelConfigFromPthArgs(pth.model_string), path);
    ck.tensors = std::move(pth.state_dict);
    ck.dtype = DTypeSummary(ck.tensors);
    InferDimsFromTensors(&ck.config, ck.tensors, path);
    return ck;
  } else {
    Fail("weights ", path, ": expected a directory, a .safetensors file or a .pth checkpoint");
  }
  if (!fs::exists(ck.config_path, ec))
    Fail(ck.weights_path, ": no config.json beside it (", ck.config_path, ")");
  ck.config = ReadConfigFile(ck.config_path);
  ck.tensors = io::LoadSafetensors(ck.weights_path).tensors;
  ck.dtype = DTypeSummary(ck.tensors);
  InferDimsFromTensors(&ck.config, ck.tensors, ck.weights_path);
  return ck;
}

Dust3r BuildModel(const Checkpoint& ck) {
  Dust3r model(ck.config);
  // Canonical names for everything in the file.
  std::map<std::string, at::Tensor> tensors;
  std::vector<std::string> conflicting;
  for (const auto& [name, t] : ck.tensors) {
    CheckFinite(t, ck.weights_path + ": tensor " + name);
    std::smatch m;
    std::string canonical = name;
    if (std::regex_match(name, m, kLayerRnAlias)) {
      canonical = m[1].str() + "layer" + std::to_string(std::stoi(m[2].str()) + 1) + "_rn.weight";
    }
    auto [it, inserted] = tensors.emplace(canonical, t);
    if (!inserted && !(it->second.sizes() == t.sizes() &&
                       torch::equal(it->second.to(torch::kFloat32), t.to(torch::kFloat32)))) {
      conflicting.push_back(name);
    }
  }
  if (!conflicting.empty()) {
    Fail(ck.weights_path, ": aliased DPT tensors differ from their twin: ", JoinNames(conflicting));
  }
  const bool has_dec2 = std::any_of(tensors.begin(), tensors.end(), [](const auto& kv) {
    return kv.first.rfind("dec_blocks2.", 0) == 0;
  });
  if (!has_dec2) {
    std::map<std::string, at::Tensor> extra;
    for (const auto& [name, t] : tensors) {
      if (name.rfind("dec_blocks.", 0) == 0) extra.emplace("dec_blocks2." + name.substr(11), t);
    }
    tensors.insert(extra.begin(), extra.end());
  }

  std::vector<std::string> missing, unexpected, bad_shape;
  auto params = model->named_parameters(true);
  std::set<std::string> expected;
  for (const auto& item : params) expected.insert(item.key());
  for (const auto& [name, t] : tensors) {
    if (!expected.count(name)) unexpected.push_back(name);
  }
  for (const auto& name : expected) {
    if (!tensors.count(name)) missing.push_back(name);
  }
  if (!missing.empty()) Fail(ck.weights_path, ": missing tensors: ", JoinNames(missing));
  if (!unexpected.empty()) Fail(ck.weights_path, ": unexpected tensors: ", JoinNames(unexpected));
  torch::NoGradGuard no_grad;
  for (auto& item : params) {
    const at::Tensor& src = tensors.at(item.key());
    if (src.sizes() != item.value().sizes()) {
      std::ostringstream s;
      s << item.key() << " " << src.sizes() << " (model expects " << item.value().sizes() << ")";
      bad_shape.push_back(s.str());
      continue;
    }
    item.value().copy_(src);
  }
  if (!bad_shape.empty())
    Fail(ck.weights_path, ": tensors with the wrong shape: ", JoinNames(bad_shape, 4));
  model->eval();
  return model;
}

Dust3r LoadModel(const std::string& path) { return BuildModel(ReadCheckpoint(path)); }

Dust3r RandomModel(const ModelConfig& config, uint64_t seed) {
  torch::manual_seed(seed);
  Dust3r model(config);
  torch::NoGradGuard no_grad;
  for (auto& m : model->modules(true)) {
    if (auto* lin = m->as<torch::nn::Linear>()) {
      torch::nn::init::xavier_uniform_(lin->weight);
      if (lin->bias.defined()) lin->bias.zero_();
    } else if (auto* ln = m->as<torch::nn::LayerNorm>()) {
      ln->weight.fill_(1.0);
      ln->bias.zero_();
    }
  }
  torch::nn::init::normal_(model->mask_token, 0.0, 0.02);
  model->eval();
  return model;
}

std::vector<std::string> LoadMatchingWeights(Dust3r& model, const std::string& path) {
  const Checkpoint checkpoint = ReadCheckpoint(path);
  std::vector<std::string> kept;
  size_t copied = 0;
  torch::NoGradGuard no_grad;
  for (auto& item : model->named_parameters(true)) {
    const auto it = checkpoint.tensors.find(item.key());
    if (it == checkpoint.tensors.end() || !it->second.sizes().equals(item.value().sizes())) {
      kept.push_back(item.key());
      continue;
    }
    item.value().copy_(it->second.to(item.value().options()));
    ++copied;
  }
  if (copied == 0)
    Fail(checkpoint.weights_path, ": no tensor matches the model's names and shapes");
  return kept;
}

void SaveModel(Dust3r& model, const std::string& dir, bool half_precision) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) Fail("cannot create directory ", dir, ": ", ec.message());
  std::map<std::string, at::Tensor> tensors;
  for (const auto& item : model->named_parameters(true)) {
    at::Tensor t = item.value().detach().to(torch::kCPU);
    tensors.emplace(item.key(), half_precision ? t.to(torch::kFloat16) : t.to(torch::kFloat32));
  }
  io::SaveSafetensors((fs::path(dir) / "model.safetensors").string(), tensors, {{"format", "pt"}});
  nlohmann::json j = model->config().ToJson();
  WriteFileAtomic((fs::path(dir) / "config.json").string(), io::DumpJsonWithInfinity(j) + "\n");
}

std::string DescribeModel(Dust3r& model, const std::string& dtype, int64_t prompt_length) {
  const ModelConfig& config = model->config();
  const ParameterCounts c = CountParameters(*model);
  std::ostringstream s;
  const auto row = [&s](const char* name, int64_t n, const std::string& note) {
    std::ostringstream millions;
    millions << std::fixed << std::setprecision(2) << n / 1e6 << "M";
    s << "  " << std::left << std::setw(12) << name << std::right << std::setw(10) << millions.str()
      << (note.empty() ? "" : "  " + note) << "\n";
  };
  s << "architecture: " << config.Summary() << "\n"
    << "depth mode:   " << config.depth_mode.mode
    << ", conf mode: " << (config.conf_mode ? config.conf_mode->mode : "none") << "\n"
    << "dtype:        " << dtype << "\n"
    << "parameters (aliased tensors counted once):\n";
  row("patch embed", c.patch_embed, "");
  row("encoder", c.encoder, "");
  row("decoders", c.decoder, "");
  row("head 1", c.head1, "");
  row("head 2", c.head2, "");
  row("other", c.other, "(mask token)");
  row("total", c.total(), "(" + std::to_string(c.total()) + ")");
  const int64_t deep = config.enc_depth * prompt_length * config.enc_embed_dim;
  const int64_t shallow = prompt_length * config.enc_embed_dim;
  s << "Test3R prompts (Np = " << prompt_length
    << ", tuned at test time, not in the checkpoint):\n";
  row("deep", deep, "(" + std::to_string(deep) + ")");
  row("shallow", shallow, "(" + std::to_string(shallow) + ")");
  return s.str();
}

}  // namespace test3r::model
