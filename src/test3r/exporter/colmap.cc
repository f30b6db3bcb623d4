// COLMAP text model (sparse/0/{cameras,images,points3D}.txt): one PINHOLE camera per image at the
// original resolution, world-to-camera poses, and the masked points (evenly subsampled), each
// observed by the one pixel it came from so that the tracks and the 2-D points agree.

#include <torch/torch.h>

#include <cstdio>
#include <sstream>

#include "test3r/exporter/internal.h"

namespace test3r::exporter::internal {

namespace {

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

}  // namespace

ColmapText ColmapModel(const std::vector<View>& views, const Points& points, int max_points) {
  ColmapText out;
  const size_t total = points.size();
  const size_t limit = max_points > 0 ? static_cast<size_t>(max_points) : total;
  const size_t stride = total > limit ? (total + limit - 1) / limit : 1;

  // Observations per image: (x, y) in COLMAP pixels (centre of pixel (0, 0) at (0.5, 0.5)) and
  // the 3-D point id.
  struct Obs {
    double x, y;
    size_t id;
  };
  std::vector<std::vector<Obs>> obs(views.size());
  std::ostringstream pts;
  pts << "# 3D point list with one line of data per point:\n"
      << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
  std::ostringstream body;
  size_t id = 0;
  for (size_t k = 0; k < total; k += stride) {
    ++id;
    const View& v = views[points.view[k]];
    const int row = points.pixel[k] / v.width, col = points.pixel[k] % v.width;
    const double x = (col + 0.5 + v.image->crop_x) / v.image->scale_x;
    const double y = (row + 0.5 + v.image->crop_y) / v.image->scale_y;
    auto& list = obs[v.index];
    body << id << " " << Num(points.xyz[3 * k]) << " " << Num(points.xyz[3 * k + 1]) << " "
         << Num(points.xyz[3 * k + 2]) << " " << int(points.rgb[3 * k]) << " "
         << int(points.rgb[3 * k + 1]) << " " << int(points.rgb[3 * k + 2]) << " 0 "
         << (v.index + 1) << " " << list.size() << "\n";
    list.push_back({x, y, id});
  }
  out.num_points = id;
  pts << "# Number of points: " << id << ", mean track length: " << (id ? 1 : 0) << "\n"
      << body.str();
  out.points3d = pts.str();

  std::ostringstream cams;
  cams << "# Camera list with one line of data per camera:\n"
       << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
       << "# Number of cameras: " << views.size() << "\n";
  std::ostringstream ims;
  ims << "# Image list with two lines of data per image:\n"
      << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
      << "# Number of images: " << views.size() << ", mean observations per image: "
      << (views.empty() ? 0.0 : static_cast<double>(id) / views.size()) << "\n";
  for (const View& v : views) {
    const int cam_id = v.index + 1;
    const Intrinsics& k = v.k_original;
    cams << cam_id << " PINHOLE " << v.image->original_width << " " << v.image->original_height
         << " " << Num(k.fx) << " " << Num(k.fy) << " " << Num(k.cx + 0.5) << " " << Num(k.cy + 0.5)
         << "\n";
    const at::Tensor w2c = v.cam_to_world.inverse();
    const auto q = RotationToQuaternionWxyz(w2c.narrow(0, 0, 3).narrow(1, 0, 3));
    ims << cam_id << " " << Num(q[0]) << " " << Num(q[1]) << " " << Num(q[2]) << " " << Num(q[3])
        << " " << Num(w2c[0][3].item<double>()) << " " << Num(w2c[1][3].item<double>()) << " "
        << Num(w2c[2][3].item<double>()) << " " << cam_id << " " << v.name << "\n";
    bool first = true;
    for (const Obs& o : obs[v.index]) {
      ims << (first ? "" : " ") << Num(o.x) << " " << Num(o.y) << " " << o.id;
      first = false;
    }
    ims << "\n";
  }
  out.cameras = cams.str();
  out.images = ims.str();
  return out;
}

}  // namespace test3r::exporter::internal
