#include "test3r/recon/pairs_file.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>

#include "test3r/io/safetensors.h"
#include "test3r/util/error.h"
#include "test3r/util/finite.h"

namespace test3r::recon {

namespace {

const char* const kFormat = "test3r-pairs";

std::string Indexed(const std::string& name, size_t i) { return name + "." + std::to_string(i); }

at::Tensor F32(const at::Tensor& t) {
  return t.detach().to(torch::kCPU, torch::kFloat32).contiguous();
}

bool AllSameShape(const align::PairPredictions& p) {
  for (size_t e = 0; e < p.edges.size(); ++e) {
    if (p.pts3d_i[e].sizes() != p.pts3d_i[0].sizes() ||
        p.pts3d_j[e].sizes() != p.pts3d_i[0].sizes())
      return false;
  }
  return true;
}

std::string Str(const std::vector<int64_t>& v) {
  std::string s = "[";
  for (size_t k = 0; k < v.size(); ++k) s += (k ? ", " : "") + std::to_string(v[k]);
  return s + "]";
}
std::string Shape(const at::Tensor& t) { return Str(t.sizes().vec()); }

}  // namespace

void SavePairs(const std::string& path, const align::PairPredictions& p,
               const std::vector<image::Image>& images, bool store_rgb) {
  const size_t num_edges = p.edges.size();
  if (num_edges == 0) Fail("cannot save ", path, ": no pairs");
  if (p.pts3d_i.size() != num_edges || p.conf_i.size() != num_edges ||
      p.pts3d_j.size() != num_edges || p.conf_j.size() != num_edges)
    Fail("cannot save ", path, ": predictions and edges differ in count");
  int n = 0;
  for (const auto& [i, j] : p.edges) n = std::max({n, i + 1, j + 1});
  std::vector<std::vector<int64_t>> shapes(n);
  for (size_t e = 0; e < num_edges; ++e) {
    shapes[p.edges[e].first] = {p.pts3d_i[e].size(0), p.pts3d_i[e].size(1)};
    shapes[p.edges[e].second] = {p.pts3d_j[e].size(0), p.pts3d_j[e].size(1)};
  }
  std::map<std::string, at::Tensor> t;
  at::Tensor edges = torch::zeros({static_cast<int64_t>(num_edges), 2}, torch::kFloat32);
  for (size_t e = 0; e < num_edges; ++e) {
    edges[e][0] = p.edges[e].first;
    edges[e][1] = p.edges[e].second;
  }
  t["edges"] = edges;
  at::Tensor shape_t = torch::zeros({n, 2}, torch::kFloat32);
  for (int i = 0; i < n; ++i) {
    if (shapes[i].empty()) Fail("cannot save ", path, ": image ", i, " is in no pair");
    shape_t[i][0] = shapes[i][0];
    shape_t[i][1] = shapes[i][1];
  }
  t["image_shapes"] = shape_t;
  if (AllSameShape(p)) {
    t["pred1.pts3d"] = F32(torch::stack(p.pts3d_i));
    t["pred1.conf"] = F32(torch::stack(p.conf_i));
    t["pred2.pts3d_in_other_view"] = F32(torch::stack(p.pts3d_j));
    t["pred2.conf"] = F32(torch::stack(p.conf_j));
  } else {
    for (size_t e = 0; e < num_edges; ++e) {
      t[Indexed("pred1.pts3d", e)] = F32(p.pts3d_i[e]);
      t[Indexed("pred1.conf", e)] = F32(p.conf_i[e]);
      t[Indexed("pred2.pts3d_in_other_view", e)] = F32(p.pts3d_j[e]);
      t[Indexed("pred2.conf", e)] = F32(p.conf_j[e]);
    }
  }
  std::map<std::string, std::string> meta = {{"format", kFormat}, {"version", "1"}};
  if (!images.empty()) {
    if (static_cast<int>(images.size()) != n)
      Fail("cannot save ", path, ": ", images.size(), " images for ", n, " scene images");
    nlohmann::json paths = nlohmann::json::array();
    at::Tensor original = torch::zeros({n, 2}, torch::kFloat32);
    at::Tensor scale = torch::zeros({n, 2}, torch::kFloat64);
    at::Tensor crop = torch::zeros({n, 2}, torch::kFloat32);
    for (int i = 0; i < n; ++i) {
      const image::Image& im = images[i];
      paths.push_back(im.path);
      original[i][0] = im.original_height;
      original[i][1] = im.original_width;
      scale[i][0] = im.scale_x;
      scale[i][1] = im.scale_y;
      crop[i][0] = im.crop_x;
      crop[i][1] = im.crop_y;
      if (store_rgb && im.rgb.defined()) {
        if (im.rgb.size(0) != shapes[i][0] || im.rgb.size(1) != shapes[i][1])
          Fail("cannot save ", path, ": image ", i, " is ", Shape(im.rgb), ", its predictions ",
               Str(shapes[i]));
        // float16 holds 0..255 exactly at half the size of float32.
        t[Indexed("images.rgb", i)] = im.rgb.to(torch::kCPU, torch::kHalf).contiguous();
      }
    }
    t["images.original_shape"] = original;
    t["images.scale"] = scale.to(torch::kFloat32);
    t["images.crop"] = crop;
    meta["paths"] = paths.dump();
  }
  io::SaveSafetensors(path, t, meta);
}

PairsFile LoadPairs(const std::string& path) {
  const io::TensorFile f = io::LoadSafetensors(path);
  if (auto it = f.metadata.find("format"); it != f.metadata.end() && it->second != kFormat)
    Fail(path, ": metadata format is '", it->second, "', expected '", kFormat, "'");
  const at::Tensor edges = f.at("edges").to(torch::kFloat64);
  if (edges.dim() != 2 || edges.size(1) != 2 || edges.size(0) == 0)
    Fail(path, ": tensor 'edges' must be [E, 2] with E >= 1, got ", Shape(edges));
  const int64_t num_edges = edges.size(0);
  PairsFile out;
  int n = 0;
  for (int64_t e = 0; e < num_edges; ++e) {
    const double a = edges[e][0].item<double>(), b = edges[e][1].item<double>();
    if (a != std::floor(a) || b != std::floor(b) || a < 0 || b < 0 || a == b)
      Fail(path, ": edges[", e, "] = (", a, ", ", b, ") is not a pair of distinct image indices");
    out.predictions.edges.emplace_back(static_cast<int>(a), static_cast<int>(b));
    n = std::max({n, static_cast<int>(a) + 1, static_cast<int>(b) + 1});
  }

  const bool stacked = f.has("pred1.pts3d");
  auto get = [&](const std::string& name, int64_t e) -> at::Tensor {
    if (stacked) {
      const at::Tensor& all = f.at(name);
      if (all.dim() < 1 || all.size(0) != num_edges)
        Fail(path, ": tensor '", name, "' has ", Shape(all), ", expected ", num_edges,
             " edges first");
      return F32(all[e]);
    }
    return F32(f.at(Indexed(name, static_cast<size_t>(e))));
  };
  std::vector<std::vector<int64_t>> shapes(n);
  auto check = [&](int image, const at::Tensor& pts, const at::Tensor& conf, const char* what,
                   int64_t e) {
    if (pts.dim() != 3 || pts.size(2) != 3 || conf.dim() != 2 || conf.size(0) != pts.size(0) ||
        conf.size(1) != pts.size(1))
      Fail(path, ": edge ", e, " ", what, ": pts3d ", Shape(pts), " and conf ", Shape(conf),
           " are not [H, W, 3] and [H, W]");
    const std::vector<int64_t> hw = {pts.size(0), pts.size(1)};
    if (shapes[image].empty()) shapes[image] = hw;
    if (shapes[image] != hw)
      Fail(path, ": image ", image, " is ", Str(shapes[image]), " in one pair and ", Str(hw),
           " in edge ", e);
    const std::string edge = path + ": edge " + std::to_string(e) + " " + what;
    CheckFinite(pts, edge + " pts3d");
    CheckPositive(conf, edge + " conf");
  };
  for (int64_t e = 0; e < num_edges; ++e) {
    const auto [i, j] = out.predictions.edges[e];
    out.predictions.pts3d_i.push_back(get("pred1.pts3d", e));
    out.predictions.conf_i.push_back(get("pred1.conf", e));
    out.predictions.pts3d_j.push_back(get("pred2.pts3d_in_other_view", e));
    out.predictions.conf_j.push_back(get("pred2.conf", e));
    check(i, out.predictions.pts3d_i.back(), out.predictions.conf_i.back(), "view 1", e);
    check(j, out.predictions.pts3d_j.back(), out.predictions.conf_j.back(), "view 2", e);
  }
  for (int i = 0; i < n; ++i)
    if (shapes[i].empty()) Fail(path, ": image ", i, " is in no pair (indices must be 0..n-1)");
  if (f.has("image_shapes")) {
    const at::Tensor s = f.at("image_shapes").to(torch::kFloat64);
    if (s.dim() != 2 || s.size(0) != n || s.size(1) != 2)
      Fail(path, ": tensor 'image_shapes' is ", Shape(s), ", expected [", n, ", 2]");
    for (int i = 0; i < n; ++i) {
      if (s[i][0].item<double>() != shapes[i][0] || s[i][1].item<double>() != shapes[i][1])
        Fail(path, ": image_shapes[", i, "] differs from its predictions ", Str(shapes[i]));
    }
  }

  std::vector<std::string> paths;
  if (auto it = f.metadata.find("paths"); it != f.metadata.end()) {
    try {
      paths = nlohmann::json::parse(it->second).get<std::vector<std::string>>();
    } catch (const std::exception&) {
      Fail(path, ": metadata 'paths' is not a JSON list of strings");
    }
    if (static_cast<int>(paths.size()) != n)
      Fail(path, ": metadata 'paths' has ", paths.size(), " entries for ", n, " images");
  }
  auto per_image = [&](const std::string& name) -> at::Tensor {
    if (!f.has(name)) return {};
    const at::Tensor t = f.at(name).to(torch::kFloat64);
    if (t.dim() != 2 || t.size(0) != n || t.size(1) != 2)
      Fail(path, ": tensor '", name, "' is ", Shape(t), ", expected [", n, ", 2]");
    return t;
  };
  const at::Tensor original = per_image("images.original_shape");
  const at::Tensor scale = per_image("images.scale");
  const at::Tensor crop = per_image("images.crop");
  for (int i = 0; i < n; ++i) {
    image::Image im;
    im.height = static_cast<int>(shapes[i][0]);
    im.width = static_cast<int>(shapes[i][1]);
    im.original_height = original.defined() ? original[i][0].item<int>() : im.height;
    im.original_width = original.defined() ? original[i][1].item<int>() : im.width;
    if (scale.defined()) {
      im.scale_x = scale[i][0].item<double>();
      im.scale_y = scale[i][1].item<double>();
    }
    if (crop.defined()) {
      im.crop_x = crop[i][0].item<double>();
      im.crop_y = crop[i][1].item<double>();
    }
    if (!paths.empty()) im.path = paths[i];
    const std::string rgb_name = Indexed("images.rgb", i);
    if (f.has(rgb_name)) {
      const at::Tensor rgb = f.at(rgb_name);
      if (rgb.dim() != 3 || rgb.size(0) != im.height || rgb.size(1) != im.width || rgb.size(2) != 3)
        Fail(path, ": tensor '", rgb_name, "' is ", Shape(rgb), ", expected [", im.height, ", ",
             im.width, ", 3]");
      im.rgb = rgb.to(torch::kFloat32).round().clamp(0, 255).to(torch::kUInt8).contiguous();
    }
    out.images.push_back(std::move(im));
  }
  return out;
}

}  // namespace test3r::recon
