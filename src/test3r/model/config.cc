#include "test3r/model/config.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <optional>
#include <sstream>
#include <system_error>
#include <type_traits>

#include "test3r/io/python_literal.h"
#include "test3r/util/error.h"

namespace test3r::model {

namespace {

RegressionMode ParseMode(const nlohmann::json& j, const std::string& key,
                         const std::string& source) {
  if (!j.is_array() || j.size() != 3 || !j[0].is_string() || !j[1].is_number() ||
      !j[2].is_number()) {
    Fail(source, ": ", key, " must be [mode, vmin, vmax], got ", j.dump());
  }
  RegressionMode m{j[0].get<std::string>(), j[1].get<double>(), j[2].get<double>()};
  return m;
}

nlohmann::json ModeToJson(const RegressionMode& m) {
  return nlohmann::json::array({m.mode, m.vmin, m.vmax});
}

// An integer-valued JSON number that fits an int (nlohmann's get<int> casts without checking: a
// float out of range is undefined behaviour and 4294967320 would become 24).
int ToInt(const nlohmann::json& v, const std::string& key, const std::string& source) {
  if (v.is_number_integer() || v.is_number_unsigned()) {
    const bool fits = v.is_number_unsigned()
                          ? v.get<uint64_t>() <= uint64_t{std::numeric_limits<int>::max()}
                          : v.get<int64_t>() >= std::numeric_limits<int>::min() &&
                                v.get<int64_t>() <= std::numeric_limits<int>::max();
    if (fits) return static_cast<int>(v.get<int64_t>());
  } else if (v.is_number_float()) {
    const double value = v.get<double>();
    if (value == std::floor(value) && value >= std::numeric_limits<int>::min() &&
        value <= std::numeric_limits<int>::max())
      return static_cast<int>(value);
  }
  Fail(source, ": config key '", key, "' must be an integer that fits 32 bits, got ", v.dump());
}

template <typename T>
void ReadIf(const nlohmann::json& j, const char* key, T* out, const std::string& source) {
  if (!j.contains(key) || j[key].is_null()) return;
  if constexpr (std::is_same_v<T, int>) {
    *out = ToInt(j[key], key, source);
  } else {
    try {
      *out = j[key].get<T>();
    } catch (const std::exception&) {
      Fail(source, ": config key '", key, "' has an invalid value ", j[key].dump());
    }
  }
}

// The number after `prefix` when the whole rest of `text` is one (std::stod/stoi threw
// std::invalid_argument on "RoPE" and read "RoPE100abc" as 100); nullopt otherwise.
template <typename T>
std::optional<T> NumberAfter(const std::string& text, const std::string& prefix) {
  if (text.rfind(prefix, 0) != 0 || text.size() == prefix.size()) return std::nullopt;
  T value{};
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data() + prefix.size(), end, value);
  if (ec != std::errc() || ptr != end) return std::nullopt;
  return value;
}

}  // namespace

double ModelConfig::rope_freq() const {
  const auto freq = NumberAfter<double>(pos_embed, "RoPE");
  return freq && std::isfinite(*freq) ? *freq : 0.0;
}

void ModelConfig::SetDefaultDptHooks() {
  const int64_t l2 = dec_depth;  // 64 bits: 3 * dec_depth overflows an int for huge depths
  dpt.hooks = {0, static_cast<int>(l2 * 2 / 4), static_cast<int>(l2 * 3 / 4), dec_depth};
  dpt.dim_tokens = {enc_embed_dim, dec_embed_dim, dec_embed_dim, dec_embed_dim};
}

OptionSpec SizeOption(int* size) {
  return OptionSpec{"size", size,
                    "network input: 0 = the model's own (the long side of its img_size); 224 = "
                    "upstream's square crop; else the long side, a multiple of the patch size"}
      .Range(0, InputSize::kMaxSize);
}

InputSize ModelConfig::Input(int requested) const {
  const int size = requested == 0 ? std::max(img_size[0], img_size[1]) : requested;
  const int min_size = InputSize::kMinPatches * patch_size;
  if (size != InputSize::kSquareCropSize &&
      (size % patch_size != 0 || size < min_size || size > InputSize::kMaxSize)) {
    FailOption("size", size, "expected ", InputSize::kSquareCropSize,
               " (square crop) or a long side that is a multiple of the model's patch size ",
               patch_size, " from ", min_size, " to ", InputSize::kMaxSize);
  }
  return InputSize{size, patch_size};
}

ModelConfig ModelConfig::FromJson(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object()) Fail(source, ": model config is not a JSON object");
  ModelConfig c;
  ReadIf(j, "output_mode", &c.output_mode, source);
  ReadIf(j, "head_type", &c.head_type, source);
  if (j.contains("depth_mode")) c.depth_mode = ParseMode(j["depth_mode"], "depth_mode", source);
  if (j.contains("conf_mode")) {
    if (j["conf_mode"].is_null())
      c.conf_mode.reset();
    else
      c.conf_mode = ParseMode(j["conf_mode"], "conf_mode", source);
  }
  ReadIf(j, "enc_embed_dim", &c.enc_embed_dim, source);
  ReadIf(j, "enc_depth", &c.enc_depth, source);
  ReadIf(j, "enc_num_heads", &c.enc_num_heads, source);
  ReadIf(j, "dec_embed_dim", &c.dec_embed_dim, source);
  ReadIf(j, "dec_depth", &c.dec_depth, source);
  ReadIf(j, "dec_num_heads", &c.dec_num_heads, source);
  ReadIf(j, "mlp_ratio", &c.mlp_ratio, source);
  if (j.contains("img_size")) {
    const auto& s = j["img_size"];
    if (s.is_number())
      c.img_size = {ToInt(s, "img_size", source), ToInt(s, "img_size", source)};
    else if (s.is_array() && s.size() == 2)
      c.img_size = {ToInt(s[0], "img_size", source), ToInt(s[1], "img_size", source)};
    else
      Fail(source, ": img_size must be an int or [H, W], got ", s.dump());
  }
  ReadIf(j, "patch_size", &c.patch_size, source);
  ReadIf(j, "pos_embed", &c.pos_embed, source);
  ReadIf(j, "patch_embed_cls", &c.patch_embed_cls, source);
  ReadIf(j, "landscape_only", &c.landscape_only, source);
  ReadIf(j, "norm_im2_in_dec", &c.norm_im2_in_dec, source);
  ReadIf(j, "freeze", &c.freeze, source);
  ReadIf(j, "local_feat_dim", &c.local_feat_dim, source);
  ReadIf(j, "two_confs", &c.two_confs, source);
  ReadIf(j, "hidden_dim_factor", &c.hidden_dim_factor, source);

  // Validate what this implementation supports, with the offending value in the message.
  if (c.pos_embed.rfind("RoPE", 0) != 0) {
    Fail(source, ": pos_embed '", c.pos_embed,
         "' is not supported (only RoPE<freq>, as in all DUSt3R checkpoints)");
  }
  if (!(c.rope_freq() > 0))
    Fail(source, ": invalid RoPE frequency in pos_embed '", c.pos_embed, "'");
  if (c.patch_embed_cls != "PatchEmbedDust3R" && c.patch_embed_cls != "ManyAR_PatchEmbed") {
    Fail(source, ": unknown patch_embed_cls '", c.patch_embed_cls, "'");
  }
  if (c.head_type != "linear" && c.head_type != "dpt" && c.head_type != "catmlp+dpt") {
    Fail(source, ": unsupported head_type '", c.head_type, "' (linear, dpt or catmlp+dpt)");
  }
  if (c.output_mode != "pts3d" && c.output_mode.rfind("pts3d+desc", 0) != 0) {
    Fail(source, ": unsupported output_mode '", c.output_mode, "'");
  }
  if ((c.head_type == "catmlp+dpt") != (c.output_mode != "pts3d")) {
    Fail(source, ": head_type '", c.head_type, "' does not fit output_mode '", c.output_mode, "'");
  }
  if (c.output_mode != "pts3d") {
    const auto desc_dim = NumberAfter<int>(c.output_mode, "pts3d+desc");
    if (!desc_dim || *desc_dim <= 0)
      Fail(source, ": output_mode '", c.output_mode, "' must be pts3d+desc<positive dim>");
    if (c.local_feat_dim == 0) c.local_feat_dim = *desc_dim;
  }
  // Upper bounds far above any DUSt3R (ViT-L: 1024 wide, 24 deep, 16 heads), so that a typo in a
  // config builds no layers until memory runs out.
  struct Bounded {
    const char* name;
    int value, max;
  };
  for (const Bounded& b :
       {Bounded{"enc_embed_dim", c.enc_embed_dim, 8192}, Bounded{"enc_depth", c.enc_depth, 128},
        Bounded{"enc_num_heads", c.enc_num_heads, 256},
        Bounded{"dec_embed_dim", c.dec_embed_dim, 8192}, Bounded{"dec_depth", c.dec_depth, 128},
        Bounded{"dec_num_heads", c.dec_num_heads, 256},
        Bounded{"patch_size", c.patch_size, InputSize::kMaxSize}}) {
    if (b.value <= 0 || b.value > b.max)
      Fail(source, ": ", b.name, " ", b.value, " must be in [1, ", b.max, "]");
  }
  if (c.img_size[0] <= 0 || c.img_size[1] <= 0 || c.img_size[0] % c.patch_size != 0 ||
      c.img_size[1] % c.patch_size != 0)
    Fail(source, ": img_size ", c.img_size[0], "x", c.img_size[1],
         " is not a positive multiple of patch_size ", c.patch_size);
  // enc_mlp_dim() / dec_mlp_dim() cast the products to int.
  const double widest_mlp = std::max(c.enc_embed_dim, c.dec_embed_dim) * c.mlp_ratio;
  if (!(c.mlp_ratio > 0) || !(widest_mlp <= std::numeric_limits<int>::max()) ||
      std::min(c.enc_embed_dim, c.dec_embed_dim) * c.mlp_ratio < 1)
    Fail(source, ": mlp_ratio ", c.mlp_ratio, " gives no valid MLP width for embed dims ",
         c.enc_embed_dim, " and ", c.dec_embed_dim);
  if (c.enc_embed_dim % c.enc_num_heads != 0 || (c.enc_embed_dim / c.enc_num_heads) % 4 != 0) {
    Fail(source, ": enc_embed_dim ", c.enc_embed_dim, " must split into enc_num_heads ",
         c.enc_num_heads, " heads of a multiple of 4 dims (2-D RoPE)");
  }
  if (c.dec_embed_dim % c.dec_num_heads != 0 || (c.dec_embed_dim / c.dec_num_heads) % 4 != 0) {
    Fail(source, ": dec_embed_dim ", c.dec_embed_dim, " must split into dec_num_heads ",
         c.dec_num_heads, " heads of a multiple of 4 dims (2-D RoPE)");
  }
  const std::string& dm = c.depth_mode.mode;
  if (dm != "exp" && dm != "linear" && dm != "square")
    Fail(source, ": unsupported depth_mode '", dm, "'");
  if (c.conf_mode && c.conf_mode->mode != "exp" && c.conf_mode->mode != "sigmoid") {
    Fail(source, ": unsupported conf_mode '", c.conf_mode->mode, "'");
  }
  c.SetDefaultDptHooks();
  return c;
}

nlohmann::json ModelConfig::ToJson() const {
  nlohmann::json j;
  j["output_mode"] = output_mode;
  j["head_type"] = head_type;
  j["depth_mode"] = ModeToJson(depth_mode);
  j["conf_mode"] = conf_mode ? ModeToJson(*conf_mode) : nlohmann::json();
  j["enc_embed_dim"] = enc_embed_dim;
  j["enc_depth"] = enc_depth;
  j["enc_num_heads"] = enc_num_heads;
  j["dec_embed_dim"] = dec_embed_dim;
  j["dec_depth"] = dec_depth;
  j["dec_num_heads"] = dec_num_heads;
  j["mlp_ratio"] = mlp_ratio;
  j["img_size"] = img_size;
  j["patch_size"] = patch_size;
  j["patch_embed_cls"] = patch_embed_cls;
  j["pos_embed"] = pos_embed;
  j["landscape_only"] = landscape_only;
  j["freeze"] = freeze;
  if (local_feat_dim > 0) {
    j["local_feat_dim"] = local_feat_dim;
    j["two_confs"] = two_confs;
    j["hidden_dim_factor"] = hidden_dim_factor;
  }
  return j;
}

std::string ModelConfig::Summary() const {
  std::ostringstream s;
  s << "encoder ViT " << enc_embed_dim << "d x " << enc_depth << " (" << enc_num_heads
    << " heads), decoder " << dec_embed_dim << "d x " << dec_depth << " (" << dec_num_heads
    << " heads) x2, head " << head_type;
  if (is_dpt()) {
    s << " (feature " << dpt.feature_dim << ", last " << dpt.last_dim << ", layers "
      << dpt.layer_dims[0] << "/" << dpt.layer_dims[1] << "/" << dpt.layer_dims[2] << "/"
      << dpt.layer_dims[3] << ", hooks " << dpt.hooks[0] << "," << dpt.hooks[1] << ","
      << dpt.hooks[2] << "," << dpt.hooks[3] << ")";
  }
  s << ", patch " << patch_size << ", " << pos_embed << ", output " << output_mode;
  return s.str();
}

namespace {
std::string ReplaceAll(std::string s, const std::string& from, const std::string& to) {
  for (size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size())) {
    s.replace(at, from.size(), to);
  }
  return s;
}
}  // namespace

nlohmann::json ModelConfigFromPthArgs(const std::string& model_string) {
  if (model_string.empty()) Fail("model string: empty (the checkpoint has no args.model)");
  const std::string rewritten = ReplaceAll(model_string, "ManyAR_PatchEmbed", "PatchEmbedDust3R");
  std::string class_name;
  nlohmann::json config = io::ParseModelString(rewritten, &class_name);
  const size_t dot = class_name.rfind('.');
  const std::string base = dot == std::string::npos ? class_name : class_name.substr(dot + 1);
  if (base != "AsymmetricCroCo3DStereo" && base != "AsymmetricMASt3R") {
    Fail("model string: unsupported model class '", io::Printable(class_name),
         "' (AsymmetricCroCo3DStereo or AsymmetricMASt3R)");
  }
  config["landscape_only"] = false;
  return config;
}

}  // namespace test3r::model
