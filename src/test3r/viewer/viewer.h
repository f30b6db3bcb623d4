#pragma once

// A self-contained browser page of a reconstruction: one HTML file that opens from file:// with no
// network and no server. three.js (pinned in viewer/package.json) and the page's own scripts
// (viewer/src) are embedded into this library at build time; the points and cameras are embedded
// into the page as base64 little-endian float32 / uint8 blocks. docs/viewer.md describes the page.

#include <array>
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace test3r::viewer {

// One camera. DUSt3R's (OpenCV's) convention: x right, y down, z forward; pixel (row v, col u)
// sits at (u, v), so the image spans [-0.5, width - 0.5] x [-0.5, height - 0.5].
struct ViewerCamera {
  std::string name;                     // shown on the page, e.g. the image's file name
  std::array<double, 16> cam_to_world;  // row-major 4x4
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;  // the image the intrinsics refer to
  std::string
      thumbnail_jpeg;  // JPEG bytes of the image at any size; "" draws an untextured frustum
};

// A triangle mesh in the world frame (test3r reconstruct --mesh), drawn with its vertex colours
// when the page's mesh toggle is on. Embedded whole (not subsampled).
struct ViewerMesh {
  std::vector<float> xyz;           // 3 per vertex
  std::vector<uint8_t> rgb;         // 3 per vertex
  std::vector<uint32_t> triangles;  // 3 vertex indices per triangle
};

// Plain data, one entry per point in each array.
struct ViewerScene {
  std::vector<float> xyz;            // 3 per point, world frame
  std::vector<uint8_t> rgb;          // 3 per point
  std::vector<float> confidence;     // 1 per point; the page draws the points above its threshold
  std::vector<int32_t> image_index;  // 1 per point: the camera whose image it came from
  std::vector<ViewerCamera> cameras;
  // Shown as a table (nested objects as dotted keys): images, size, alignment loss, timings,
  // Test3R settings...
  nlohmann::json run_info = nlohmann::json::object();
  std::optional<ViewerMesh> mesh;

  size_t num_points() const { return confidence.size(); }
};

struct ViewerOptions {
  // Points embedded per scene: above this, a uniform subsample (every (n / max_points)-th point)
  // and the page says so; at or below it, every point.
  size_t max_points = 500000;
  // The page's initial confidence threshold (points with confidence > threshold are drawn, as in
  // the exports' masks): the one the exports used.
  double conf_threshold = 3;
  std::string title = "test3r";
};

// Points with confidence > threshold: what the page reports at that threshold when the scene is
// under the cap (and what scene.ply holds when threshold is the export threshold). Compared in
// float32, as LibTorch compares the float confidences with the threshold for the masks.
size_t PointsAbove(const ViewerScene& scene, double threshold);

// The page as a string, and written atomically to `path`. Error naming the value when the scene is
// inconsistent (array sizes, image index out of range, non-finite coordinate or confidence, a mesh
// triangle naming a vertex it does not have).
std::string ViewerHtml(const ViewerScene& scene, const ViewerOptions& options = {});
void WriteViewerHtml(const std::string& path, const ViewerScene& scene,
                     const ViewerOptions& options = {});

// ---- several scenes side by side (the demo's page) ----

struct PointCloud {
  std::vector<float> xyz;    // 3 per point
  std::vector<uint8_t> rgb;  // 3 per point, or empty (grey)
};

using MetricCell = std::variant<std::string, double>;
struct MetricTable {
  std::vector<std::string> columns;
  std::vector<std::vector<MetricCell>> rows;  // each as long as columns
};

struct NamedScene {
  std::string name;  // e.g. "DUSt3R + Test3R"
  const ViewerScene* scene = nullptr;
};

// The scenes share one camera (orbiting one view moves them all), so they should be expressed in
// one frame, e.g. registered to the ground truth, which then overlays every view as a toggle.
struct ComparisonPage {
  std::vector<NamedScene> scenes;
  MetricTable metrics;                     // shown in the panel; may be empty
  std::optional<PointCloud> ground_truth;  // subsampled to options.max_points as the scenes are
};

std::string ComparisonHtml(const ComparisonPage& page, const ViewerOptions& options = {});
void WriteComparisonHtml(const std::string& path, const ComparisonPage& page,
                         const ViewerOptions& options = {});

// A plain page of links to other pages (e.g. the demo's one comparison page per scene), each with
// a caption shown as preformatted text (a metric table); hrefs relative to the page.
struct PageLink {
  std::string label;
  std::string href;
  std::string caption;
};
std::string LinksHtml(const std::string& title, const std::vector<PageLink>& links);
void WriteLinksHtml(const std::string& path, const std::string& title,
                    const std::vector<PageLink>& links);

// The page of an output folder: its index.html (demo) or viewer.html (reconstruct, align), as an
// absolute path; an Error naming the folder when it has neither.
std::string FindPage(const std::string& dir);
// Starts the desktop's browser on `path` (xdg-open) without waiting; an Error when there is none.
void OpenInBrowser(const std::string& path);

}  // namespace test3r::viewer
