#pragma once

// Shared by the writers of the export module (not a public API).

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "test3r/exporter/exporter.h"

namespace open3d::geometry {
class TriangleMesh;
}

namespace test3r::exporter::internal {

// One scene view on the CPU, float32 / uint8 / bool.
struct View {
  int index = 0;
  int height = 0, width = 0;
  at::Tensor pts3d;         // [H, W, 3] world
  at::Tensor conf;          // [H, W]
  at::Tensor depth;         // [H, W]
  at::Tensor mask;          // [H, W] bool
  at::Tensor rgb;           // [H, W, 3] uint8 (grey when the image has none)
  at::Tensor cam_to_world;  // [4, 4] float64
  Intrinsics k;             // network pixels
  Intrinsics k_original;    // original pixels, same convention
  const image::Image* image = nullptr;
  std::string name;  // file name for COLMAP's NAME
};

std::vector<View> PrepareViews(const align::Scene& scene, const std::vector<image::Image>& images);

// The masked points of all views, in view then row-major pixel order.
struct Points {
  std::vector<float> xyz;
  std::vector<uint8_t> rgb;
  std::vector<float> conf;
  std::vector<int> view;   // view index per point
  std::vector<int> pixel;  // row * W + col per point
  size_t size() const { return view.size(); }
};
Points MaskedPoints(const std::vector<View>& views);
// The diagonal of the bounding box of xyz (3 per point); 0 without points.
double BoundingBoxDiagonal(const std::vector<float>& xyz);

// The TSDF mesh of the masked depth maps (mesh.cc), in the world frame.
struct Mesh {
  std::vector<float> xyz;           // 3 per vertex
  std::vector<uint8_t> rgb;         // 3 per vertex
  std::vector<uint32_t> triangles;  // 3 vertex indices per triangle
  double voxel = 0;
  std::shared_ptr<open3d::geometry::TriangleMesh> surface;  // the same, with normals (mesh.ply)
  size_t num_vertices() const { return xyz.size() / 3; }
  size_t num_triangles() const { return triangles.size() / 3; }
};
// `requested` (> 0), else twice the pixel footprint at the views' median depth; an Error when no
// point is masked or the voxel is outside [extent / 4000, extent / 8] of the masked points.
double ChooseMeshVoxel(const std::vector<View>& views, const Points& points, double requested);
// An Error when the volume has no surface.
Mesh FuseMesh(const std::vector<View>& views, double voxel);
void WriteMeshPly(const Mesh& mesh, const std::string& path);
// mesh.glb: the mesh as TRIANGLES with vertex colours, in scene.glb's frame.
std::string MeshGlbBytes(const std::vector<View>& views, const Mesh& mesh);

std::string GlbBytes(const std::vector<View>& views, const Points& points, double cam_size);

struct ColmapText {
  std::string cameras, images, points3d;
  size_t num_points = 0;
};
ColmapText ColmapModel(const std::vector<View>& views, const Points& points, int max_points);

// The folder of transforms.json's images (the views' pixels at the network size).
inline constexpr const char* kNerfstudioImages = "nerfstudio_images";

// nerfstudio's transforms.json (nerfstudio.cc). `out_dir`: the folder it is published in (the
// frames name the inputs used as they are relative to it); `images`: the PNGs to write, as (path
// relative to out_dir, view index). An empty json when no view has pixels or a file.
struct NerfstudioTransforms {
  nlohmann::json json;
  std::vector<std::pair<std::string, int>> images;
};
NerfstudioTransforms Transforms(const std::vector<View>& views, const std::string& out_dir,
                                bool with_ply);

}  // namespace test3r::exporter::internal
