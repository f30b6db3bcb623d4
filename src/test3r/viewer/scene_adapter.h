#pragma once

// align::Scene + the images it was made from -> the viewer's plain data.

#include <nlohmann/json.hpp>
#include <vector>

#include "test3r/align/global_aligner.h"
#include "test3r/image/image.h"
#include "test3r/viewer/viewer.h"

namespace test3r::viewer {

struct SceneAdapterOptions {
  int thumbnail_max_side = 320;  // thumbnails are the network-resolution image shrunk to this
  int jpeg_quality = 85;
};

// Every pixel of every view with a finite point (as scene.ply, which also keeps only the masked
// ones: the scene's masks are conf > min_conf_thr, so the page at that threshold draws the same
// points), coloured from images[i].rgb (grey where undefined), with each view's camera at network
// resolution (cams-to-world, focal, principal point) and a JPEG thumbnail of its image. The
// tensors may be on any device. Error when images and views differ in number or size.
ViewerScene MakeViewerScene(const align::Scene& scene, const std::vector<image::Image>& images,
                            nlohmann::json run_info = nlohmann::json::object(),
                            const SceneAdapterOptions& options = {});

}  // namespace test3r::viewer
