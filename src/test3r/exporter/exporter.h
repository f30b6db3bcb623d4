#pragma once

// Writes an aligned scene to disk (every file atomically: temporary name, then rename). Layout of
// `out_dir` (docs/pairs_format.md describes every file and array):
//   scene.npz                    numpy arrays per image (pts3d_<i>, conf_<i>, depth_<i>, mask_<i>,
//                                rgb_<i>) and for all images (focals, cams_to_world, ...)
//   scene.ply                    binary xyz + rgb + confidence of the masked points
//   scene.glb                    masked points (POINTS) + camera frusta (LINES), glTF y-up frame
//   cameras.json                 per image: path, sizes, K (network and original), cam_to_world,
//                                the map files and the depth PNG scale
//   depth/<i>.npy, depth/<i>.png float32 depth, 16-bit PNG depth (depth = value * scale)
//   conf/<i>.npy                 float32 confidence
//   preview/<i>_depth.png, preview/<i>_conf.png   colour-mapped maps for a quick look
//   sparse/0/{cameras,images,points3D}.txt       COLMAP text model at the original resolution
//   transforms.json              nerfstudio's cameras (OpenGL camera axes, OPENCV model) of the
//                                images it names: nerfstudio_images/<i>.png, the network-size
//                                pixels, for resized inputs; the input file itself otherwise
//   viewer.html                  the self-contained browser page (viewer/): every point with its
//                                confidence, the cameras with their images, the run's numbers
//                                (and the mesh as a toggle, with --mesh)
//   mesh.ply, mesh.glb           with --mesh only: the masked depth maps fused in a TSDF (Open3D),
//                                triangles with vertex colours (and normals in the PLY)
// <i> is the image index written with three digits (000, 001, ...).

#include <ATen/core/Tensor.h>

#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "test3r/align/global_aligner.h"
#include "test3r/image/image.h"
#include "test3r/util/options.h"

namespace test3r::exporter {

// Points of one viewer.html page: about 15 bytes each in the page, so at most ~150 MB.
inline constexpr size_t kMaxViewerPoints = 10000000;

struct ExportOptions {
  bool npz = true, ply = true, glb = true, colmap = true, maps = true, cameras_json = true,
       transforms_json = true;
  int colmap_max_points = 100000;  // masked points written to points3D.txt (evenly subsampled)
  double cam_size = 0;             // frustum depth in scene units in scene.glb; 0 = automatic
  double min_conf_thr = 3;         // recorded in cameras.json (the masks are the scene's)
  bool pair_viewer = false;        // recorded in cameras.json
  bool viewer = true;              // viewer.html
  bool overwrite = false;          // replace an earlier run's outputs (util/output_folder.h)
  size_t viewer_points = 500000;   // points in viewer.html (a uniform subsample above this)
  bool mesh = false;               // mesh.ply and mesh.glb (TSDF fusion of the masked depth maps)
  double mesh_voxel = 0;           // TSDF voxel in scene units; 0 = twice a pixel's footprint
  nlohmann::json run_info = nlohmann::json::object();  // the page's panel (recon::DescribeRun)
};

// overwrite, cam-size, colmap-points, viewer-points, mesh, mesh-voxel.
OptionTable ExportOptionTable(ExportOptions* options);

struct ExportSummary {
  std::vector<std::string> files;  // every file written, relative to out_dir
  size_t points = 0;               // masked points (scene.ply / scene.glb)
  size_t colmap_points = 0;
  size_t mesh_vertices = 0, mesh_triangles = 0;  // with options.mesh
  double mesh_voxel = 0;                         // the voxel used
};

// "wrote N files to OUT (scene.npz, scene.ply P points, ...)" and, with a viewer page, how to
// open it.
std::string DescribeExport(const ExportSummary& summary, const std::string& out_dir);

// Pinhole intrinsics; fx = fy at network resolution.
struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<std::array<double, 3>, 3> Matrix() const;
};

// Network intrinsics (DUSt3R's pixel convention: pixel (row v, col u) sits at (u, v)) to the
// original image in the same convention: (u + 0.5 + crop_x) / scale_x - 0.5, f / scale_x (see
// image::Image). COLMAP puts pixel centres at +0.5: add 0.5 to cx, cy for its files.
Intrinsics ToOriginal(const Intrinsics& network, const image::Image& image);

// Before any work: an Error when `dir` cannot be written, holds an earlier run's outputs and not
// `overwrite`, or when the export would replace or remove one of `inputs`, the files the run reads
// (util/output_folder.h).
void CheckSceneFolder(const std::string& dir, bool overwrite,
                      const std::vector<std::string>& inputs = {});
void CheckPairFolder(const std::string& dir, bool overwrite,
                     const std::vector<std::string>& inputs = {});

// images: one per scene view, giving path, sizes, scale/crop and (when defined) rgb; views without
// rgb are coloured grey. The output directory is created; the files appear together when all are
// written, replacing an earlier run's only with options.overwrite, and never replacing or removing
// one of the images' files. Errors name the file.
ExportSummary ExportScene(const align::Scene& scene, const std::vector<image::Image>& images,
                          const std::string& out_dir, const ExportOptions& options = {});

// One pair's network output (test3r infer): pts3d_1.npy, conf_1.npy, pts3d_2.npy (view 2 in
// camera 1's frame), conf_2.npy as float32, and preview.ply with both views' points coloured by
// the images' pixels. pts [H, W, 3], conf [H, W] of each view. Returns the preview's point count.
size_t ExportPair(const at::Tensor& pts3d_1, const at::Tensor& conf_1, const at::Tensor& pts3d_2,
                  const at::Tensor& conf_2, const image::Image& image1, const image::Image& image2,
                  const std::string& out_dir, bool overwrite = false);

// The quaternion (w, x, y, z), w >= 0, of a rotation matrix [3, 3] (COLMAP's order).
std::array<double, 4> RotationToQuaternionWxyz(const at::Tensor& rotation);

}  // namespace test3r::exporter
