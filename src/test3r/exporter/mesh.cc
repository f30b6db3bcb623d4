// mesh.ply / mesh.glb: the aligned depth maps fused into a truncated signed distance volume
// (Open3D's ScalableTSDFVolume, as in KinectFusion-style pipelines), then marching cubes. Each
// view contributes only its masked pixels (confidence above the export threshold), so the
// confidences decide what reaches the surface; colours are the images' pixels.

#include <open3d/camera/PinholeCameraIntrinsic.h>
#include <open3d/geometry/Image.h>
#include <open3d/geometry/RGBDImage.h>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/io/TriangleMeshIO.h>
#include <open3d/pipelines/integration/ScalableTSDFVolume.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "test3r/exporter/internal.h"
#include "test3r/util/error.h"

namespace test3r::exporter::internal {

namespace {

// The voxel: kAutoVoxelPixels times the footprint of one pixel at the views' median depth, so the
// mesh resolves about what the depth maps resolve, whatever the scene's (arbitrary) scale.
constexpr double kAutoVoxelPixels = 2.0;
// The signed distance is truncated this many voxels from the surface: wide enough to merge views
// whose depths disagree by a few voxels, narrow enough to keep thin objects apart.
constexpr double kTruncationVoxels = 4.0;
// Voxels across the scene's extent: at least this few (a coarser grid has no surface to speak
// of) and at most this many (memory grows with the square of the count).
constexpr double kMinVoxelsAcross = 8, kMaxVoxelsAcross = 4000;

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// depth / focal over the masked pixels with a positive finite depth, median per view, median of
// the views; 0 when no view has one.
double MedianPixelFootprint(const std::vector<View>& views) {
  std::vector<double> per_view;
  for (const View& v : views) {
    const float* d = v.depth.data_ptr<float>();
    const bool* m = v.mask.data_ptr<bool>();
    std::vector<double> footprint;
    for (int k = 0; k < v.height * v.width; ++k)
      if (m[k] && std::isfinite(d[k]) && d[k] > 0) footprint.push_back(d[k] / v.k.fx);
    if (!footprint.empty()) per_view.push_back(Median(std::move(footprint)));
  }
  return per_view.empty() ? 0 : Median(std::move(per_view));
}

open3d::geometry::RGBDImage ViewImage(const View& v, double* max_depth) {
  open3d::geometry::Image depth, colour;
  depth.Prepare(v.width, v.height, 1, 4);
  colour.Prepare(v.width, v.height, 3, 1);
  const float* d = v.depth.data_ptr<float>();
  const bool* m = v.mask.data_ptr<bool>();
  float* out = depth.PointerAs<float>();
  for (int k = 0; k < v.height * v.width; ++k) {
    // Open3D skips pixels of depth 0: the unmasked ones and any invalid depth.
    out[k] = m[k] && std::isfinite(d[k]) && d[k] > 0 ? d[k] : 0.0f;
    *max_depth = std::max(*max_depth, double(out[k]));
  }
  std::memcpy(colour.data_.data(), v.rgb.data_ptr<uint8_t>(), colour.data_.size());
  return open3d::geometry::RGBDImage(colour, depth);
}

}  // namespace

double ChooseMeshVoxel(const std::vector<View>& views, const Points& points, double requested) {
  if (points.size() == 0)
    Fail(
        "--mesh: no point is above the confidence threshold, so there is no surface to fuse "
        "(lower --min-conf-thr)");
  const double extent = BoundingBoxDiagonal(points.xyz);
  const double voxel = requested > 0 ? requested : kAutoVoxelPixels * MedianPixelFootprint(views);
  if (!(extent > 0) || !(voxel > 0))
    Fail("--mesh: the scene's confident points span no volume (extent ", extent, ")");
  if (voxel > extent / kMinVoxelsAcross)
    Fail("--mesh-voxel ", voxel, " is too large for the scene (extent ", extent,
         "): at most extent / ", kMinVoxelsAcross, " = ", extent / kMinVoxelsAcross);
  if (voxel < extent / kMaxVoxelsAcross)
    Fail("--mesh-voxel ", voxel, " is too small for the scene (extent ", extent,
         "): at least extent / ", kMaxVoxelsAcross, " = ", extent / kMaxVoxelsAcross);
  return voxel;
}

Mesh FuseMesh(const std::vector<View>& views, double voxel) {
  namespace integration = open3d::pipelines::integration;
  integration::ScalableTSDFVolume volume(voxel, kTruncationVoxels * voxel,
                                         integration::TSDFVolumeColorType::RGB8);
  for (const View& v : views) {
    double max_depth = 0;
    const open3d::geometry::RGBDImage image = ViewImage(v, &max_depth);
    if (max_depth == 0) continue;  // nothing confident in this view
    Eigen::Matrix3d k;
    k << v.k.fx, 0, v.k.cx, 0, v.k.fy, v.k.cy, 0, 0, 1;
    const open3d::camera::PinholeCameraIntrinsic intrinsic(v.width, v.height, k);
    const at::Tensor w2c = v.cam_to_world.inverse().contiguous();
    Eigen::Matrix4d extrinsic;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) extrinsic(r, c) = w2c[r][c].item<double>();
    volume.Integrate(image, intrinsic, extrinsic);
  }
  std::shared_ptr<open3d::geometry::TriangleMesh> surface = volume.ExtractTriangleMesh();
  if (!surface || surface->triangles_.empty())
    Fail("--mesh: the fused volume has no surface at voxel ", voxel,
         " (try a smaller --mesh-voxel)");
  surface->ComputeVertexNormals();
  Mesh mesh;
  mesh.voxel = voxel;
  mesh.surface = surface;
  mesh.xyz.reserve(3 * surface->vertices_.size());
  mesh.rgb.reserve(3 * surface->vertices_.size());
  for (size_t i = 0; i < surface->vertices_.size(); ++i) {
    for (int r = 0; r < 3; ++r) {
      mesh.xyz.push_back(static_cast<float>(surface->vertices_[i][r]));
      const double c = surface->HasVertexColors() ? surface->vertex_colors_[i][r] : 0.63;
      mesh.rgb.push_back(static_cast<uint8_t>(std::lround(std::clamp(c, 0.0, 1.0) * 255)));
    }
  }
  mesh.triangles.reserve(3 * surface->triangles_.size());
  for (const Eigen::Vector3i& t : surface->triangles_)
    for (int r = 0; r < 3; ++r) mesh.triangles.push_back(static_cast<uint32_t>(t[r]));
  return mesh;
}

void WriteMeshPly(const Mesh& mesh, const std::string& path) {
  if (!open3d::io::WriteTriangleMesh(path, *mesh.surface, /*write_ascii=*/false,
                                     /*compressed=*/false, /*write_vertex_normals=*/true,
                                     /*write_vertex_colors=*/true, /*write_triangle_uvs=*/false))
    Fail("cannot write ", path);
}

}  // namespace test3r::exporter::internal
