#include "test3r/exporter/exporter.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "test3r/align/geometry.h"
#include "test3r/exporter/internal.h"
#include "test3r/io/json.h"
#include "test3r/io/npy.h"
#include "test3r/io/ply.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/output_folder.h"
#include "test3r/viewer/scene_adapter.h"
#include "test3r/viewer/viewer.h"

namespace fs = std::filesystem;

namespace test3r::exporter {
namespace {
// Top-level entries of the folders ExportScene and ExportPair write.
const std::vector<std::string> kSceneOutputNames = {
    "scene.npz", "scene.ply",    "scene.glb",       "viewer.html",
    "sparse",    "cameras.json", "transforms.json", internal::kNerfstudioImages,
    "depth",     "conf",         "preview",         "mesh.ply",
    "mesh.glb"};
const std::vector<std::string> kPairOutputNames = {"pts3d_1.npy", "conf_1.npy", "pts3d_2.npy",
                                                   "conf_2.npy", "preview.ply"};

// The images' files: the export never replaces them (an input photo inside the output folder at
// an output's path, such as OUT/depth/000.png).
std::vector<std::string> ImageFiles(const std::vector<image::Image>& images) {
  std::vector<std::string> files;
  for (const image::Image& im : images)
    if (!im.path.empty()) files.push_back(im.path);
  return files;
}
}  // namespace

std::array<std::array<double, 3>, 3> Intrinsics::Matrix() const {
  return {{{fx, 0, cx}, {0, fy, cy}, {0, 0, 1}}};
}

Intrinsics ToOriginal(const Intrinsics& k, const image::Image& im) {
  Intrinsics o;
  o.fx = k.fx / im.scale_x;
  o.fy = k.fy / im.scale_y;
  o.cx = (k.cx + 0.5 + im.crop_x) / im.scale_x - 0.5;
  o.cy = (k.cy + 0.5 + im.crop_y) / im.scale_y - 0.5;
  return o;
}

std::array<double, 4> RotationToQuaternionWxyz(const at::Tensor& rotation) {
  const at::Tensor q = align::RotmatToQuat(rotation.to(torch::kCPU, torch::kFloat64)).contiguous();
  const double* d = q.data_ptr<double>();  // x, y, z, w
  std::array<double, 4> wxyz = {d[3], d[0], d[1], d[2]};
  const double norm =
      std::sqrt(wxyz[0] * wxyz[0] + wxyz[1] * wxyz[1] + wxyz[2] * wxyz[2] + wxyz[3] * wxyz[3]);
  const double sign = wxyz[0] < 0 ? -1.0 : 1.0;
  for (double& v : wxyz) v *= sign / norm;
  return wxyz;
}

namespace internal {

std::vector<View> PrepareViews(const align::Scene& scene, const std::vector<image::Image>& images) {
  const size_t n = scene.depthmaps.size();
  if (n == 0) Fail("export: the scene has no views");
  if (images.size() != n) Fail("export: ", images.size(), " images for ", n, " scene views");
  if (scene.pts3d.size() != n || scene.conf.size() != n || scene.masks.size() != n)
    Fail("export: the scene's per-view lists differ in length");
  const at::Tensor poses = scene.poses_c2w.detach().to(torch::kCPU, torch::kFloat64);
  const at::Tensor focals = scene.focals.detach().to(torch::kCPU, torch::kFloat64).reshape({-1});
  const at::Tensor pp = scene.principal_points.detach().to(torch::kCPU, torch::kFloat64);
  std::vector<View> views(n);
  for (size_t i = 0; i < n; ++i) {
    View& v = views[i];
    v.index = static_cast<int>(i);
    v.image = &images[i];
    v.depth = scene.depthmaps[i].detach().to(torch::kCPU, torch::kFloat32).contiguous();
    v.height = static_cast<int>(v.depth.size(0));
    v.width = static_cast<int>(v.depth.size(1));
    v.pts3d = scene.pts3d[i].detach().to(torch::kCPU, torch::kFloat32).contiguous();
    v.conf = scene.conf[i].detach().to(torch::kCPU, torch::kFloat32).contiguous();
    v.mask = scene.masks[i].detach().to(torch::kCPU, torch::kBool).contiguous();
    if (images[i].height != v.height || images[i].width != v.width)
      Fail("export: image ", i, " (", images[i].path, ") is ", images[i].width, "x",
           images[i].height, " but its scene view is ", v.width, "x", v.height);
    if (images[i].rgb.defined()) {
      v.rgb = images[i].rgb.to(torch::kCPU, torch::kUInt8).contiguous();
    } else {
      v.rgb = torch::full({v.height, v.width, 3}, 160, torch::kUInt8);
    }
    v.cam_to_world = poses[i].clone();
    v.k.fx = v.k.fy = focals[i].item<double>();
    v.k.cx = pp[i][0].item<double>();
    v.k.cy = pp[i][1].item<double>();
    v.k_original = ToOriginal(v.k, images[i]);
    const std::string base = fs::path(images[i].path).filename().string();
    char fallback[32];
    std::snprintf(fallback, sizeof(fallback), "image_%03zu.png", i);
    v.name = base.empty() ? fallback : base;
  }
  return views;
}

Points MaskedPoints(const std::vector<View>& views) {
  Points p;
  for (const View& v : views) {
    const float* xyz = v.pts3d.data_ptr<float>();
    const float* c = v.conf.data_ptr<float>();
    const bool* m = v.mask.data_ptr<bool>();
    const uint8_t* rgb = v.rgb.data_ptr<uint8_t>();
    const int count = v.height * v.width;
    for (int k = 0; k < count; ++k) {
      if (!m[k] || !std::isfinite(xyz[3 * k]) || !std::isfinite(xyz[3 * k + 1]) ||
          !std::isfinite(xyz[3 * k + 2]))
        continue;
      p.xyz.insert(p.xyz.end(), xyz + 3 * k, xyz + 3 * k + 3);
      p.rgb.insert(p.rgb.end(), rgb + 3 * k, rgb + 3 * k + 3);
      p.conf.push_back(c[k]);
      p.view.push_back(v.index);
      p.pixel.push_back(k);
    }
  }
  return p;
}

double BoundingBoxDiagonal(const std::vector<float>& xyz) {
  if (xyz.size() < 3) return 0;
  float lo[3], hi[3];
  for (int r = 0; r < 3; ++r) lo[r] = hi[r] = xyz[r];
  for (size_t k = 0; k + 2 < xyz.size(); k += 3)
    for (int r = 0; r < 3; ++r) {
      lo[r] = std::min(lo[r], xyz[k + r]);
      hi[r] = std::max(hi[r], xyz[k + r]);
    }
  double d2 = 0;
  for (int r = 0; r < 3; ++r) d2 += double(hi[r] - lo[r]) * (hi[r] - lo[r]);
  return std::sqrt(d2);
}

}  // namespace internal

namespace {

using internal::View;

std::string IndexName(int i) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "%03d", i);
  return buf;
}

void MakeDir(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) Fail("cannot create output directory ", dir.string());
}

std::string EncodePng(const cv::Mat& mat, const std::string& path) {
  std::vector<uint8_t> bytes;
  if (!cv::imencode(".png", mat, bytes)) Fail("cannot encode ", path);
  return std::string(bytes.begin(), bytes.end());
}

// values / max -> 8-bit -> colormap (BGR, as imencode expects).
cv::Mat ColourMap(const at::Tensor& values, double max_value, int colormap) {
  const at::Tensor scaled =
      (values / (max_value > 0 ? max_value : 1.0)).clamp(0, 1).mul(255).round().to(torch::kUInt8);
  const at::Tensor c = scaled.contiguous();
  cv::Mat grey(static_cast<int>(c.size(0)), static_cast<int>(c.size(1)), CV_8U,
               c.data_ptr<uint8_t>());
  cv::Mat out;
  cv::applyColorMap(grey, out, colormap);
  return out;
}

nlohmann::json Mat3(const std::array<std::array<double, 3>, 3>& m) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& row : m) j.push_back(row);
  return j;
}

nlohmann::json Mat4(const at::Tensor& m) {
  nlohmann::json j = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (int c = 0; c < 4; ++c) row.push_back(m[r][c].item<double>());
    j.push_back(row);
  }
  return j;
}

void WriteNpz(const std::vector<View>& views, const align::Scene& scene, const std::string& path) {
  std::map<std::string, at::Tensor> a;
  const int64_t n = static_cast<int64_t>(views.size());
  at::Tensor focals = torch::zeros({n}, torch::kFloat32);
  at::Tensor poses = torch::zeros({n, 4, 4}, torch::kFloat32);
  at::Tensor pp = torch::zeros({n, 2}, torch::kFloat32);
  at::Tensor k = torch::zeros({n, 3, 3}, torch::kFloat32);
  at::Tensor shapes = torch::zeros({n, 2}, torch::kInt64);
  for (const View& v : views) {
    const std::string s = std::to_string(v.index);
    a["pts3d_" + s] = v.pts3d;
    a["conf_" + s] = v.conf;
    a["depth_" + s] = v.depth;
    a["mask_" + s] = v.mask;
    if (v.image->rgb.defined()) a["rgb_" + s] = v.rgb;
    focals[v.index] = v.k.fx;
    poses[v.index].copy_(v.cam_to_world.to(torch::kFloat32));
    pp[v.index][0] = v.k.cx;
    pp[v.index][1] = v.k.cy;
    const auto m = v.k.Matrix();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) k[v.index][r][c] = m[r][c];
    shapes[v.index][0] = v.height;
    shapes[v.index][1] = v.width;
  }
  a["focals"] = focals;
  a["cams_to_world"] = poses;
  a["principal_points"] = pp;
  a["intrinsics"] = k;
  a["image_shapes"] = shapes;
  a["final_loss"] = torch::full({1}, scene.final_loss, torch::kFloat64);
  a["loss_curve"] = torch::tensor(
      std::vector<double>(scene.loss_curve.begin(), scene.loss_curve.end()), torch::kFloat64);
  io::SaveNpz(path, a);
}

void WritePointsPly(const internal::Points& p, const std::string& path) {
  io::PointCloud cloud;
  cloud.xyz = p.xyz;
  cloud.rgb = p.rgb;
  cloud.confidence = p.conf;
  io::WritePly(path, cloud);
}

}  // namespace

ExportSummary ExportScene(const align::Scene& scene, const std::vector<image::Image>& images,
                          const std::string& out_dir, const ExportOptions& options) {
  torch::NoGradGuard no_grad;
  const std::vector<View> views = internal::PrepareViews(scene, images);
  const internal::Points points = internal::MaskedPoints(views);
  // The mesh's voxel first: a scene it cannot mesh fails before the folder is touched.
  const double voxel =
      options.mesh ? internal::ChooseMeshVoxel(views, points, options.mesh_voxel) : 0;
  OutputFolder folder(out_dir, kSceneOutputNames, options.overwrite, ImageFiles(images));
  const fs::path out(folder.staging());
  ExportSummary summary;
  auto rel = [&](const std::string& r) {
    summary.files.push_back(r);
    return (out / r).string();
  };
  summary.points = points.size();

  if (options.npz) WriteNpz(views, scene, rel("scene.npz"));
  if (options.ply) WritePointsPly(points, rel("scene.ply"));
  if (options.glb) {
    const std::string bytes = internal::GlbBytes(views, points, options.cam_size);
    WriteFileAtomic(rel("scene.glb"), bytes);
  }
  std::optional<internal::Mesh> mesh;
  if (options.mesh) {
    mesh = internal::FuseMesh(views, voxel);
    internal::WriteMeshPly(*mesh, rel("mesh.ply"));
    WriteFileAtomic(rel("mesh.glb"), internal::MeshGlbBytes(views, *mesh));
    summary.mesh_vertices = mesh->num_vertices();
    summary.mesh_triangles = mesh->num_triangles();
    summary.mesh_voxel = mesh->voxel;
  }
  if (options.viewer) {
    viewer::ViewerOptions page;
    page.max_points = options.viewer_points;
    page.conf_threshold = options.min_conf_thr;
    page.title = "test3r: " + fs::path(out_dir).lexically_normal().filename().string();
    viewer::ViewerScene page_scene = viewer::MakeViewerScene(scene, images, options.run_info);
    if (mesh) page_scene.mesh = viewer::ViewerMesh{mesh->xyz, mesh->rgb, mesh->triangles};
    viewer::WriteViewerHtml(rel("viewer.html"), page_scene, page);
  }
  if (options.colmap) {
    MakeDir(out / "sparse" / "0");
    const internal::ColmapText text =
        internal::ColmapModel(views, points, options.colmap_max_points);
    WriteFileAtomic(rel("sparse/0/cameras.txt"), text.cameras);
    WriteFileAtomic(rel("sparse/0/images.txt"), text.images);
    WriteFileAtomic(rel("sparse/0/points3D.txt"), text.points3d);
    summary.colmap_points = text.num_points;
  }

  std::vector<double> png_scale(views.size(), 1.0);
  if (options.maps) {
    MakeDir(out / "depth");
    MakeDir(out / "conf");
    MakeDir(out / "preview");
    double max_depth = 0, max_conf = 0;
    for (const View& v : views) {
      max_depth = std::max(max_depth, v.depth.nan_to_num(0, 0, 0).max().item<double>());
      max_conf = std::max(max_conf, v.conf.nan_to_num(0, 0, 0).max().item<double>());
    }
    for (const View& v : views) {
      const std::string id = IndexName(v.index);
      io::SaveNpy(rel("depth/" + id + ".npy"), v.depth);
      io::SaveNpy(rel("conf/" + id + ".npy"), v.conf);
      // Full 16-bit range per image; depth = value * scale (recorded in cameras.json).
      const at::Tensor d = v.depth.nan_to_num(0, 0, 0).clamp_min(0);
      const double dmax = d.max().item<double>();
      png_scale[v.index] = dmax > 0 ? dmax / 65535.0 : 1.0;
      const at::Tensor q = (d / png_scale[v.index]).round().clamp(0, 65535).to(torch::kInt32);
      cv::Mat depth16(v.height, v.width, CV_16U);
      const int32_t* qd = q.contiguous().data_ptr<int32_t>();
      for (int r = 0; r < v.height; ++r) {
        uint16_t* row = depth16.ptr<uint16_t>(r);
        for (int c = 0; c < v.width; ++c) row[c] = static_cast<uint16_t>(qd[r * v.width + c]);
      }
      const std::string depth_png = rel("depth/" + id + ".png");
      WriteFileAtomic(depth_png, EncodePng(depth16, depth_png));
      // Previews normalised over all images, as the demo does.
      const std::string dp = rel("preview/" + id + "_depth.png");
      WriteFileAtomic(dp, EncodePng(ColourMap(d, max_depth, cv::COLORMAP_INFERNO), dp));
      const std::string cp = rel("preview/" + id + "_conf.png");
      WriteFileAtomic(cp, EncodePng(ColourMap(v.conf, max_conf, cv::COLORMAP_JET), cp));
    }
  }

  if (options.cameras_json) {
    nlohmann::json j;
    j["format"] = "test3r-cameras";
    j["version"] = 1;
    j["convention"] =
        "cam_to_world: OpenCV camera axes (x right, y down, z forward); K: pixel (row v, col u) "
        "at (u, v); K_original: the same convention on the original image";
    j["num_images"] = views.size();
    j["final_loss"] = scene.final_loss;
    j["min_conf_thr"] = options.min_conf_thr;
    j["pair_viewer"] = options.pair_viewer;
    nlohmann::json list = nlohmann::json::array();
    for (const View& v : views) {
      const image::Image& im = *v.image;
      const std::string id = IndexName(v.index);
      nlohmann::json e;
      e["index"] = v.index;
      e["path"] = im.path;
      e["name"] = v.name;
      e["width"] = v.width;
      e["height"] = v.height;
      e["original_width"] = im.original_width;
      e["original_height"] = im.original_height;
      e["scale"] = {im.scale_x, im.scale_y};
      e["crop"] = {im.crop_x, im.crop_y};
      e["focal"] = v.k.fx;
      e["principal_point"] = {v.k.cx, v.k.cy};
      e["K"] = Mat3(v.k.Matrix());
      e["K_original"] = Mat3(v.k_original.Matrix());
      e["cam_to_world"] = Mat4(v.cam_to_world);
      e["masked_points"] = v.mask.sum().item<int64_t>();
      if (options.maps) {
        e["depth_npy"] = "depth/" + id + ".npy";
        e["depth_png"] = "depth/" + id + ".png";
        e["depth_png_scale"] = png_scale[v.index];
        e["conf_npy"] = "conf/" + id + ".npy";
      }
      list.push_back(e);
    }
    j["images"] = list;
    WriteFileAtomic(rel("cameras.json"), io::DumpJson(j) + "\n");
  }
  if (options.transforms_json) {
    const internal::NerfstudioTransforms t = internal::Transforms(views, out_dir, options.ply);
    if (!t.images.empty()) MakeDir(out / internal::kNerfstudioImages);
    for (const auto& [path, index] : t.images) {
      const View& v = views[index];
      cv::Mat rgb(v.height, v.width, CV_8UC3, v.rgb.data_ptr<uint8_t>()), bgr;
      cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
      const std::string file = rel(path);
      WriteFileAtomic(file, EncodePng(bgr, file));
    }
    if (!t.json.is_null()) WriteFileAtomic(rel("transforms.json"), io::DumpJson(t.json) + "\n");
  }
  folder.Commit(summary.files);
  return summary;
}

namespace {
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
}  // namespace

size_t ExportPair(const at::Tensor& pts3d_1, const at::Tensor& conf_1, const at::Tensor& pts3d_2,
                  const at::Tensor& conf_2, const image::Image& image1, const image::Image& image2,
                  const std::string& out_dir, bool overwrite) {
  OutputFolder folder(out_dir, kPairOutputNames, overwrite, ImageFiles({image1, image2}));
  const fs::path out(folder.staging());
  io::SaveNpy((out / "pts3d_1.npy").string(), pts3d_1.to(torch::kFloat32));
  io::SaveNpy((out / "conf_1.npy").string(), conf_1.to(torch::kFloat32));
  io::SaveNpy((out / "pts3d_2.npy").string(), pts3d_2.to(torch::kFloat32));
  io::SaveNpy((out / "conf_2.npy").string(), conf_2.to(torch::kFloat32));
  io::PointCloud cloud;
  AppendPoints(pts3d_1, conf_1, image1.rgb, &cloud);
  AppendPoints(pts3d_2, conf_2, image2.rgb, &cloud);
  io::WritePly((out / "preview.ply").string(), cloud);
  folder.Commit(kPairOutputNames);
  return cloud.size();
}

void CheckSceneFolder(const std::string& dir, bool overwrite,
                      const std::vector<std::string>& inputs) {
  CheckOutputFolder(dir, kSceneOutputNames, overwrite, inputs);
}

void CheckPairFolder(const std::string& dir, bool overwrite,
                     const std::vector<std::string>& inputs) {
  CheckOutputFolder(dir, kPairOutputNames, overwrite, inputs);
}

OptionTable ExportOptionTable(ExportOptions* o) {
  return {{"overwrite", &o->overwrite,
           "replace the outputs of an earlier run in the output folder (the files it recorded and "
           "this run does not write are removed)"},
          OptionSpec{"cam-size", &o->cam_size, "camera frustum depth in scene.glb (0 = automatic)"}
              .Range(0, 1e6),
          OptionSpec{"colmap-points", &o->colmap_max_points,
                     "at most this many points in sparse/0/points3D.txt"}
              .Range(0, 100000000),
          OptionSpec{"viewer-points", &o->viewer_points,
                     "at most this many points in viewer.html (a uniform subsample above)"}
              .Range(1, kMaxViewerPoints),
          {"mesh", &o->mesh,
           "also fuse the confident depth maps into a TSDF and write mesh.ply and mesh.glb (and "
           "a mesh toggle in viewer.html)"},
          OptionSpec{"mesh-voxel", &o->mesh_voxel,
                     "TSDF voxel size in scene units with --mesh (0 = twice the pixel footprint at "
                     "the median depth)"}
              .Range(0, 1e9)};
}

std::string DescribeExport(const ExportSummary& s, const std::string& out) {
  const bool page = std::find(s.files.begin(), s.files.end(), "viewer.html") != s.files.end();
  std::ostringstream text;
  text << "wrote " << s.files.size() << " files to " << out << " (scene.npz, scene.ply " << s.points
       << " points, scene.glb, cameras.json, sparse/0 with " << s.colmap_points
       << " points, transforms.json, depth/, conf/, preview/" << (page ? ", viewer.html" : "");
  if (s.mesh_triangles > 0)
    text << ", mesh.ply and mesh.glb " << s.mesh_triangles << " triangles at voxel "
         << s.mesh_voxel;
  text << ")\n";
  if (page) text << "open " << out << "/viewer.html in a browser to see the reconstruction\n";
  return text.str();
}

}  // namespace test3r::exporter
