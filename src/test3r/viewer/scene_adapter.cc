#include "test3r/viewer/scene_adapter.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test3r/util/error.h"

namespace test3r::viewer {

namespace {

std::string Thumbnail(const at::Tensor& rgb, const SceneAdapterOptions& options) {
  const at::Tensor pixels = rgb.to(torch::kCPU, torch::kUInt8).contiguous();
  const int h = static_cast<int>(pixels.size(0));
  const int w = static_cast<int>(pixels.size(1));
  cv::Mat view(h, w, CV_8UC3, pixels.data_ptr<uint8_t>());
  cv::Mat bgr;
  cv::cvtColor(view, bgr, cv::COLOR_RGB2BGR);
  const double scale = std::min(1.0, double(options.thumbnail_max_side) / std::max(h, w));
  if (scale < 1.0) cv::resize(bgr, bgr, cv::Size(), scale, scale, cv::INTER_AREA);
  std::vector<uchar> jpeg;
  if (!cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, options.jpeg_quality}))
    Fail("viewer: cannot encode a ", w, "x", h, " thumbnail as JPEG");
  return std::string(jpeg.begin(), jpeg.end());
}

}  // namespace

ViewerScene MakeViewerScene(const align::Scene& scene, const std::vector<image::Image>& images,
                            nlohmann::json run_info, const SceneAdapterOptions& options) {
  const size_t n = scene.pts3d.size();
  if (n == 0) Fail("viewer: the scene has no views");
  if (images.size() != n) Fail("viewer: ", images.size(), " images for ", n, " scene views");
  if (scene.conf.size() != n)
    Fail("viewer: the scene has ", scene.conf.size(), " confidence maps for ", n, " views");
  const at::Tensor poses = scene.poses_c2w.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  const at::Tensor focals = scene.focals.detach().to(torch::kCPU, torch::kFloat64).reshape({-1});
  const at::Tensor pp = scene.principal_points.detach().to(torch::kCPU, torch::kFloat64);
  if (poses.size(0) != static_cast<int64_t>(n) || focals.size(0) != static_cast<int64_t>(n))
    Fail("viewer: the scene has ", poses.size(0), " poses and ", focals.size(0), " focals for ", n,
         " views");
  ViewerScene out;
  out.run_info = std::move(run_info);
  for (size_t i = 0; i < n; ++i) {
    const at::Tensor pts = scene.pts3d[i].detach().to(torch::kCPU, torch::kFloat32).contiguous();
    const at::Tensor conf = scene.conf[i].detach().to(torch::kCPU, torch::kFloat32).contiguous();
    const int h = static_cast<int>(pts.size(0));
    const int w = static_cast<int>(pts.size(1));
    if (conf.numel() != int64_t{h} * w)
      Fail("viewer: view ", i, " has ", conf.numel(), " confidences for ", w, "x", h, " points");
    const image::Image& im = images[i];
    if (im.rgb.defined() && (im.rgb.size(0) != h || im.rgb.size(1) != w))
      Fail("viewer: image ", i, " (", im.path, ") is ", im.rgb.size(1), "x", im.rgb.size(0),
           " but its scene view is ", w, "x", h);
    const at::Tensor rgb = im.rgb.defined() ? im.rgb.to(torch::kCPU, torch::kUInt8).contiguous()
                                            : torch::full({h, w, 3}, 160, torch::kUInt8);
    const float* xyz = pts.data_ptr<float>();
    const float* c = conf.data_ptr<float>();
    const uint8_t* colour = rgb.data_ptr<uint8_t>();
    for (int k = 0; k < h * w; ++k) {
      if (!std::isfinite(xyz[3 * k]) || !std::isfinite(xyz[3 * k + 1]) ||
          !std::isfinite(xyz[3 * k + 2]) || !std::isfinite(c[k]))
        continue;
      out.xyz.insert(out.xyz.end(), xyz + 3 * k, xyz + 3 * k + 3);
      out.rgb.insert(out.rgb.end(), colour + 3 * k, colour + 3 * k + 3);
      out.confidence.push_back(c[k]);
      out.image_index.push_back(static_cast<int32_t>(i));
    }
    ViewerCamera cam;
    const std::string base = std::filesystem::path(im.path).filename().string();
    cam.name = base.empty() ? "image " + std::to_string(i) : base;
    const at::Tensor pose = poses[i];
    for (int r = 0; r < 4; ++r)
      for (int col = 0; col < 4; ++col) cam.cam_to_world[4 * r + col] = pose[r][col].item<double>();
    cam.fx = cam.fy = focals[i].item<double>();
    cam.cx = pp[i][0].item<double>();
    cam.cy = pp[i][1].item<double>();
    cam.width = w;
    cam.height = h;
    // A degenerate alignment (e.g. upstream's focal estimate clipped to 0 for a weak model) must
    // not hide the rest: the frustum is drawn with a 60 degree field of view and the camera says
    // why.
    bool finite_pose = true;
    for (double v : cam.cam_to_world) finite_pose = finite_pose && std::isfinite(v);
    if (!(cam.fx > 0) || !std::isfinite(cam.fx) || !std::isfinite(cam.cx) ||
        !std::isfinite(cam.cy) || !finite_pose) {
      cam.fx = cam.fy = std::max(w, h) / (2 * std::tan(M_PI / 6));
      cam.cx = w / 2.0;
      cam.cy = h / 2.0;
      if (!finite_pose) cam.cam_to_world = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
      cam.name += " (degenerate camera: focal " + std::to_string(focals[i].item<double>()) + ")";
    }
    if (im.rgb.defined()) cam.thumbnail_jpeg = Thumbnail(rgb, options);
    out.cameras.push_back(std::move(cam));
  }
  return out;
}

}  // namespace test3r::viewer
