// Rendering whole scenes in parallel and writing them in the 7Scenes layout.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "test3r/synth/synth.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::synth {

namespace {

void Validate(const SynthOptions& o) {
  CheckRangesOf(o, SynthOptionTable);
  if (o.scenes < 1 || o.views < 1)
    Fail("need at least one scene and one view, got ", o.scenes, " scenes of ", o.views, " views");
  if (o.width < 16 || o.height < 16 || o.width > 8192 || o.height > 8192) {
    Fail("image size ", o.width, "x", o.height, " is outside 16..8192");
  }
}

// Runs fn(k) for k in [0, n) on `threads` threads (0: all cores), each taking the next job. Each
// call writes only its own outputs, so the result does not depend on the scheduling.
void ParallelJobs(int n, int threads, const std::function<void(int)>& fn) {
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int workers = std::max(1, std::min(n, threads > 0 ? threads : hw));
  std::atomic<int> next{0};
  std::exception_ptr error;
  std::mutex mutex;
  auto work = [&] {
    for (int k = next++; k < n; k = next++) {
      try {
        fn(k);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!error) error = std::current_exception();
        next = n;  // stop handing out jobs
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < workers; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

std::string Encode(const cv::Mat& image, const std::string& what) {
  std::vector<uchar> bytes;
  if (!cv::imencode(".png", image, bytes)) Fail("cannot encode ", what, " as PNG");
  return std::string(bytes.begin(), bytes.end());
}

std::string MatrixText(const double* m, int rows, int cols) {
  std::string out;
  char buf[32];
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      std::snprintf(buf, sizeof(buf), "%.9g", m[r * cols + c]);
      out += buf;
      out += c + 1 < cols ? " " : "\n";
    }
  }
  return out;
}

void WriteView(const View& v, const std::string& stem) {
  cv::Mat bgr;
  cv::cvtColor(v.rgb, bgr, cv::COLOR_RGB2BGR);
  WriteFileAtomic(stem + ".color.png", Encode(bgr, stem + ".color.png"));
  cv::Mat mm(v.depth.size(), CV_16UC1);
  for (int j = 0; j < v.depth.rows; ++j) {
    for (int i = 0; i < v.depth.cols; ++i) {
      const double d = std::round(1000.0 * v.depth.at<float>(j, i));
      mm.at<uint16_t>(j, i) = d > 0 && d < 65535 ? static_cast<uint16_t>(d) : 0;
    }
  }
  WriteFileAtomic(stem + ".depth.proj.png", Encode(mm, stem + ".depth.proj.png"));
  WriteFileAtomic(stem + ".pose.txt", MatrixText(v.camera.cam_to_world.data(), 4, 4));
  const double k[9] = {v.camera.fx, 0, v.camera.cx, 0, v.camera.fy, v.camera.cy, 0, 0, 1};
  WriteFileAtomic(stem + ".intrinsics.txt", MatrixText(k, 3, 3));
}

}  // namespace

std::vector<View> RenderScene(const SynthOptions& options, int index) {
  Validate(options);
  const SceneSpec scene = MakeScene(options.seed, index, options.style);
  const std::vector<Camera> cams = MakeCameras(scene, options.seed, index, options);
  std::vector<View> views(cams.size());
  ParallelJobs(static_cast<int>(cams.size()), options.threads, [&](int v) {
    views[v] = RenderView(scene, cams[v], options.width, options.height, options.antialias);
  });
  return views;
}

void WriteDataset(const SynthOptions& options, const std::string& out_dir,
                  const std::function<void(int done, int total)>& progress) {
  Validate(options);
  std::vector<SceneSpec> scenes;
  std::vector<std::vector<Camera>> cams;
  for (int s = 0; s < options.scenes; ++s) {
    scenes.push_back(MakeScene(options.seed, s, options.style));
    cams.push_back(MakeCameras(scenes.back(), options.seed, s, options));
    char name[32];
    std::snprintf(name, sizeof(name), "scene_%03d", s);
    const fs::path dir = fs::path(out_dir) / name;
    std::error_code ec;
    fs::create_directories(dir / "seq-01", ec);
    if (ec) Fail("cannot create ", (dir / "seq-01").string(), ": ", ec.message());
    WriteFileAtomic((dir / "TestSplit.txt").string(), "sequence1\n");
    WriteFileAtomic((dir / "TrainSplit.txt").string(), "sequence1\n");
  }
  nlohmann::json meta = {{"generator", "test3r synth"},
                         {"layout", "7scenes"},
                         {"seed", options.seed},
                         {"style", StyleName(options.style)},
                         {"scenes", options.scenes},
                         {"views", options.views},
                         {"width", options.width},
                         {"height", options.height},
                         {"focal_range_in_widths", {options.focal_min, options.focal_max}},
                         {"antialias", options.antialias},
                         {"depth", "uint16 PNG, millimetres, z in the camera frame, 0 invalid"},
                         {"pose", "cam-to-world 4x4, OpenCV camera axes, world y up"}};
  WriteFileAtomic((fs::path(out_dir) / "synth.json").string(), meta.dump(2) + "\n");

  const int total = options.scenes * options.views;
  std::atomic<int> done{0};
  std::mutex progress_mutex;
  ParallelJobs(total, options.threads, [&](int k) {
    const int s = k / options.views, v = k % options.views;
    const View view =
        RenderView(scenes[s], cams[s][v], options.width, options.height, options.antialias);
    char stem[64];
    std::snprintf(stem, sizeof(stem), "scene_%03d/seq-01/frame-%06d", s, v);
    WriteView(view, (fs::path(out_dir) / stem).string());
    const int n = ++done;
    if (progress) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      progress(n, total);
    }
  });
}

OptionTable SynthOptionTable(SynthOptions* o) {
  return {
      OptionSpec{"scenes", &o->scenes, "number of scenes"}.Range(1, 100000),
      OptionSpec{"views", &o->views, "views per scene"}.Range(1, 10000),
      OptionSpec{"seed", &o->seed, "random seed (same seed, same files)"}.AnyValue(),
      OptionSpec{"width", &o->width, "image width"}.Range(16, 8192),
      OptionSpec{"height", &o->height, "image height"}.Range(16, 8192),
      OptionSpec{"antialias", &o->antialias, "RGB samples per pixel along each axis"}.Range(1, 16),
      OptionSpec{"threads", &o->threads, "rendering threads (0 = all cores)"}.Range(0, 1024)};
}

}  // namespace test3r::synth
