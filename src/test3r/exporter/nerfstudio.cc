// nerfstudio's transforms.json (docs.nerf.studio, "Data conventions"): per frame a file_path
// relative to the file and a camera-to-world transform_matrix in the OpenGL/Blender camera
// convention (x right, y up, z back: OpenCV's y and z axes negated); the OPENCV camera model with
// fl_x, fl_y, cx, cy, w, h at the size of the image file_path names (top-level keys when every
// frame has the same value, per-frame keys otherwise) and no distortion. nerfstudio shoots the ray
// of pixel (0, 0) through its centre at (0.5, 0.5), as COLMAP does, so cx = u + 0.5 of DUSt3R's
// principal point. The world frame is the scene's (the one of scene.ply, named as ply_file_path).

#include <torch/torch.h>

#include <cstdio>
#include <filesystem>
#include <system_error>

#include "test3r/exporter/internal.h"
#include "test3r/image/image_header.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::exporter::internal {

namespace {

// The image file at exactly the network size, as stored (no resize, no crop, and no EXIF
// rotation: its header declares width x height): nerfstudio can read it in place.
bool UsableAsIs(const View& v) {
  const image::Image& im = *v.image;
  if (im.path.empty() || im.scale_x != 1.0 || im.scale_y != 1.0 || im.crop_x != 0.0 ||
      im.crop_y != 0.0 || im.original_width != v.width || im.original_height != v.height)
    return false;
  std::error_code ec;
  if (!fs::is_regular_file(im.path, ec)) return false;
  try {
    const auto dims = image::ReadImageDims(ReadFile(im.path));
    return dims && dims->width == v.width && dims->height == v.height;
  } catch (const std::exception&) {
    return false;
  }
}

// `path` relative to the folder `dir` (both made absolute; symbolic links resolved where they
// exist), with '/' separators.
std::string RelativeTo(const std::string& path, const std::string& dir) {
  std::error_code ec;
  fs::path p = fs::weakly_canonical(fs::absolute(path), ec);
  if (ec) p = fs::absolute(path).lexically_normal();
  fs::path d = fs::weakly_canonical(fs::absolute(dir), ec);
  if (ec) d = fs::absolute(dir).lexically_normal();
  return p.lexically_relative(d).generic_string();
}

}  // namespace

NerfstudioTransforms Transforms(const std::vector<View>& views, const std::string& out_dir,
                                bool with_ply) {
  NerfstudioTransforms out;
  nlohmann::json frames = nlohmann::json::array();
  for (const View& v : views) {
    const image::Image& im = *v.image;
    nlohmann::json f;
    Intrinsics k = v.k;
    int w = v.width, h = v.height;
    if (UsableAsIs(v)) {
      f["file_path"] = RelativeTo(im.path, out_dir);
    } else if (im.rgb.defined()) {
      char name[48];
      std::snprintf(name, sizeof(name), "%s/%03d.png", kNerfstudioImages, v.index);
      f["file_path"] = name;
      out.images.push_back({name, v.index});
    } else if (!im.path.empty()) {
      // No pixels (pairs without images): the original file, with the cameras at its size.
      f["file_path"] = RelativeTo(im.path, out_dir);
      k = v.k_original;
      w = im.original_width;
      h = im.original_height;
    } else {
      continue;  // nothing nerfstudio could load
    }
    f["fl_x"] = k.fx;
    f["fl_y"] = k.fy;
    f["cx"] = k.cx + 0.5;
    f["cy"] = k.cy + 0.5;
    f["w"] = w;
    f["h"] = h;
    // OpenCV camera axes -> OpenGL: negate the camera's y and z columns.
    const at::Tensor c2w = v.cam_to_world.to(torch::kFloat64);
    nlohmann::json m = nlohmann::json::array();
    for (int r = 0; r < 4; ++r) {
      nlohmann::json row = nlohmann::json::array();
      for (int c = 0; c < 4; ++c) {
        const double value = c2w[r][c].item<double>();
        row.push_back((c == 1 || c == 2) && r < 3 ? -value : value);
      }
      m.push_back(row);
    }
    f["transform_matrix"] = m;
    f["colmap_im_id"] = v.index + 1;  // the image's id in sparse/0 (nerfstudio's own key)
    frames.push_back(f);
  }
  if (frames.empty()) return out;
  nlohmann::json j;
  j["camera_model"] = "OPENCV";
  // A value every frame shares goes to the top level (nerfstudio reads each key either way).
  for (const char* key : {"fl_x", "fl_y", "cx", "cy", "w", "h"}) {
    bool same = true;
    for (const auto& f : frames) same = same && f[key] == frames[0][key];
    if (!same) continue;
    j[key] = frames[0][key];
    for (auto& f : frames) f.erase(key);
  }
  for (const char* key : {"k1", "k2", "p1", "p2"}) j[key] = 0.0;
  if (with_ply) j["ply_file_path"] = "scene.ply";
  j["frames"] = frames;
  out.json = j;
  return out;
}

}  // namespace test3r::exporter::internal
