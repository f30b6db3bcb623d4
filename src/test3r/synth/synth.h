#pragma once

// Procedural indoor-like scenes and a small ray caster, to make posed multi-view RGB-D data with
// exact ground truth: a room (floor, ceiling, four walls, wall panels), boxes and spheres with
// procedural textures, one point light with optional hard shadows, and cameras on an arc around
// the centre of the room, all looking at the same objects. Everything is a pure function of the
// seed (own PRNG, no std distributions), so the same seed gives the same bytes whatever the thread
// count. Styles change textures, colours and lighting (for domain-shift experiments).

#include <array>
#include <cstdint>
#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "test3r/util/options.h"

namespace test3r::synth {

enum class Style {
  kMixed,     // every pattern, moderate colours, point light with shadows and some gloss
  kPastel,    // pale, low-contrast smooth textures, bright ambient light, no shadows
  kContrast,  // saturated high-frequency checkers / stripes / tiles, dark ambient, hard shadows
};
Style ParseStyle(const std::string& name);  // "mixed", "pastel", "contrast"; Error otherwise
std::string StyleName(Style style);

using Vec3 = std::array<double, 3>;
using Pose = std::array<double, 16>;  // 4x4 row-major

enum class Pattern { kSolid, kChecker, kStripes, kTiles, kNoise, kMarble, kGradient, kRings };

struct Material {
  Pattern pattern = Pattern::kSolid;
  Vec3 colour_a{0.5, 0.5, 0.5};  // linear RGB albedo in [0, 1]
  Vec3 colour_b{0.5, 0.5, 0.5};
  double scale = 0.25;  // pattern period, metres
  Vec3 axis{1, 0, 0};   // stripes / gradient / rings direction (unit)
  double specular = 0;  // Blinn-Phong weight
  double shininess = 32;
  uint32_t noise_seed = 0;
};

struct Box {  // rotated about the vertical axis
  Vec3 centre;
  Vec3 half;  // half extents in the box frame
  double yaw = 0;
  Material material;
};

struct Sphere {
  Vec3 centre;
  double radius = 0;
  Material material;
};

// World frame: y up, the floor at y = 0, the room centred on x = z = 0 (metres).
struct SceneSpec {
  Vec3 room_min, room_max;
  std::array<Material, 6> walls;  // floor, ceiling, -x, +x, -z, +z
  std::vector<Box> boxes;         // furniture-like boxes and thin panels on the walls
  std::vector<Sphere> spheres;
  Vec3 light{0, 2.5, 0};
  Vec3 light_colour{1, 1, 1};
  double light_power = 1;
  double ambient = 0.25;
  bool shadows = true;
  Vec3 focus{0, 0.5, 0};  // what the cameras look at
};

// A pinhole camera with OpenCV axes (x right, y down, z forward): pixel (row j, col i) is the
// image point (u, v) = (i, j), as DUSt3R.
struct Camera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  Pose cam_to_world{};
};

struct View {
  cv::Mat rgb;    // CV_8UC3, RGB order
  cv::Mat depth;  // CV_32FC1, z in the camera frame, metres (every pixel hits the room)
  Camera camera;
};

struct SynthOptions {
  int scenes = 1;
  int views = 4;  // per scene
  uint64_t seed = 0;
  Style style = Style::kMixed;
  int width = 128;
  int height = 96;
  // Focal length range in units of the image width (f_pixels = f * width), drawn once per scene;
  // 0.7..1.1 is a horizontal field of view of about 49 to 71 degrees.
  double focal_min = 0.7;
  double focal_max = 1.1;
  int antialias = 2;  // RGB samples per pixel along each axis (depth is the pixel centre's)
  int threads = 0;    // rendering threads; 0 = all cores
};

// scenes, views, seed, width, height, antialias, threads (style and focal range are parsed by the
// caller: ParseStyle).
OptionTable SynthOptionTable(SynthOptions* options);

// The procedural scene and cameras of scene `index` of a dataset: a pure function of (seed, index).
SceneSpec MakeScene(uint64_t seed, int index, Style style);
std::vector<Camera> MakeCameras(const SceneSpec& scene, uint64_t seed, int index,
                                const SynthOptions& options);

// Ray casts one view (single-threaded).
View RenderView(const SceneSpec& scene, const Camera& camera, int width, int height,
                int antialias = 2);

// All views of scene `index`, rendered in parallel.
std::vector<View> RenderScene(const SynthOptions& options, int index);

// Writes the dataset in the 7Scenes layout that eval's loaders read (see docs/evaluation.md):
//   out/synth.json                         the options and the layout
//   out/scene_XXX/TestSplit.txt, TrainSplit.txt   "sequence1"
//   out/scene_XXX/seq-01/frame-NNNNNN.color.png        RGB
//   out/scene_XXX/seq-01/frame-NNNNNN.depth.proj.png   uint16 millimetres, 0 = invalid
//   out/scene_XXX/seq-01/frame-NNNNNN.pose.txt         4x4 cam-to-world (OpenCV axes)
//   out/scene_XXX/seq-01/frame-NNNNNN.intrinsics.txt   3x3 K (not in the real 7Scenes)
// progress(done, total) is called after each written view. Files are written atomically.
void WriteDataset(const SynthOptions& options, const std::string& out_dir,
                  const std::function<void(int done, int total)>& progress = {});

}  // namespace test3r::synth
