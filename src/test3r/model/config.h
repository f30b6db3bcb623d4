#pragma once

// The architecture of a DUSt3R-family network, read from a Hugging Face config.json, from the model
// string of an official .pth checkpoint, or completed from tensor shapes. No LibTorch here.

#include <array>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "test3r/util/options.h"

namespace test3r::model {

// Upstream's (mode, vmin, vmax) triplets for the depth and confidence post-processing.
struct RegressionMode {
  std::string mode = "exp";
  double vmin = -std::numeric_limits<double>::infinity();
  double vmax = std::numeric_limits<double>::infinity();
};

// DPT head dimensions; upstream hard-codes feature 256, last 128, layer dims 96/192/384/768 and
// hooks [0, dec_depth/2, 3*dec_depth/4, dec_depth]. Checkpoints may differ: they are inferred from
// shapes.
struct DptDims {
  int feature_dim = 256;
  int last_dim = 128;
  std::array<int, 4> layer_dims{96, 192, 384, 768};
  std::array<int, 4> hooks{0, 6, 9, 12};
  std::array<int, 4> dim_tokens{1024, 768, 768, 768};
};

// The network input: how images are resized and cropped for a model (upstream load_images).
struct InputSize {
  // 224: the short side becomes 224, then a centre square crop (upstream's 224 mode); any other
  // value: the long side, then a centre crop to multiples of patch_size (upstream's 512 mode).
  int size = 0;
  int patch_size = 0;
  bool square_crop() const { return size == kSquareCropSize; }
  // The network height of a 4:3 landscape photo (its width is `size`; 224: square).
  int LandscapeHeight() const {
    return square_crop() ? size : size * 3 / 4 / patch_size * patch_size;
  }
  static constexpr int kSquareCropSize = 224;
  static constexpr int kMaxSize = 2048;
  static constexpr int kMinPatches = 4;
};

// The size option of every command that runs the network (ModelConfig::Input reads it).
OptionSpec SizeOption(int* size);

struct ModelConfig {
  // Defaults are upstream's (AsymmetricCroCo3DStereo + CroCoNet constructor defaults).
  std::string output_mode = "pts3d";  // "pts3d" or MASt3R's "pts3d+desc<D>"
  std::string head_type = "linear";   // "linear", "dpt", MASt3R's "catmlp+dpt"
  RegressionMode depth_mode{"exp", -std::numeric_limits<double>::infinity(),
                            std::numeric_limits<double>::infinity()};
  std::optional<RegressionMode> conf_mode =
      RegressionMode{"exp", 1.0, std::numeric_limits<double>::infinity()};
  int enc_embed_dim = 768;
  int enc_depth = 12;
  int enc_num_heads = 12;
  int dec_embed_dim = 512;
  int dec_depth = 8;
  int dec_num_heads = 16;
  double mlp_ratio = 4.0;
  std::array<int, 2> img_size{224, 224};
  int patch_size = 16;
  std::string pos_embed = "cosine";
  std::string patch_embed_cls = "PatchEmbedDust3R";
  bool landscape_only = true;
  bool norm_im2_in_dec = true;
  std::string freeze = "none";
  DptDims dpt;
  // MASt3R local-feature head (catmlp+dpt): descriptor dim, extra confidence channel, MLP width.
  int local_feat_dim = 0;
  bool two_confs = false;
  int hidden_dim_factor = 4;

  double rope_freq() const;  // from pos_embed "RoPE<freq>"
  bool has_conf() const { return conf_mode.has_value(); }
  int enc_mlp_dim() const { return static_cast<int>(enc_embed_dim * mlp_ratio); }
  int dec_mlp_dim() const { return static_cast<int>(dec_embed_dim * mlp_ratio); }
  bool is_dpt() const { return head_type == "dpt" || head_type == "catmlp+dpt"; }
  // Sets hooks and dim_tokens the way upstream's create_dpt_head derives them.
  void SetDefaultDptHooks();
  // The input this model takes for a requested size: 0 = its own (the long side of img_size);
  // 224 = the square-crop mode; any other value = the long side, a multiple of patch_size from
  // kMinPatches patches to kMaxSize pixels. OptionError on "size" otherwise.
  InputSize Input(int requested = 0) const;

  // Reads the keys of a config.json (unknown keys are ignored, missing keys keep upstream
  // defaults). `source` names the file in one-line errors. Throws for unsupported architectures.
  static ModelConfig FromJson(const nlohmann::json& json, const std::string& source);
  nlohmann::json ToJson() const;
  std::string Summary() const;
};

// What upstream dust3r's load_model() builds for inference from an official checkpoint's
// args.model: the string with "ManyAR_PatchEmbed" replaced by "PatchEmbedDust3R" and
// landscape_only forced to False, parsed into the keys of the Hugging Face config.json
// (output_mode, head_type, depth_mode, ...; keys absent from the string stay absent, so that
// FromJson applies upstream's defaults). Accepts AsymmetricCroCo3DStereo and AsymmetricMASt3R.
nlohmann::json ModelConfigFromPthArgs(const std::string& model_string);

}  // namespace test3r::model
