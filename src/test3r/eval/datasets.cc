#include "test3r/eval/datasets.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "test3r/image/resample.h"
#include "test3r/io/pickle.h"
#include "test3r/model/config.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::eval {

namespace {

std::vector<std::string> SortedSubdirs(const std::string& root) {
  std::error_code ec;
  if (!fs::is_directory(root, ec)) Fail("dataset root ", root, " is not a directory");
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(root, ec)) {
    if (e.is_directory()) out.push_back(e.path().filename().string());
  }
  if (ec) Fail("cannot list ", root, ": ", ec.message());
  std::sort(out.begin(), out.end());
  return out;
}

// Reads whitespace-separated numbers (np.loadtxt of a matrix): exactly `count` finite values.
std::vector<double> ReadNumbers(const std::string& path, size_t count) {
  std::istringstream in(ReadFile(path));
  std::vector<double> v;
  std::string token;
  while (in >> token) {
    char* end = nullptr;
    const double x = std::strtod(token.c_str(), &end);
    if (end != token.c_str() + token.size() || !std::isfinite(x)) {
      Fail(path, ": '", io::EscapeForMessage(token, 40), "' is not a finite number");
    }
    v.push_back(x);
  }
  if (v.size() != count) Fail(path, ": expected ", count, " numbers, found ", v.size());
  return v;
}

Pose ToPose(const std::vector<double>& v) {
  Pose p;
  std::copy(v.begin(), v.begin() + 16, p.begin());
  return p;
}

// A single-channel 8/16-bit PNG depth map in millimetres -> metres, with the loaders' validity
// rules: `invalid_code` (when >= 0) and values outside (1 mm, 10 m] become 0.
cv::Mat ReadDepthPng(const std::string& path, int invalid_code) {
  cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) Fail("cannot read depth image ", path);
  if (raw.channels() != 1 || (raw.depth() != CV_16U && raw.depth() != CV_8U)) {
    Fail(path, ": expected a single-channel 16-bit depth PNG");
  }
  raw.convertTo(raw, CV_32F);
  cv::Mat depth(raw.size(), CV_32FC1);
  for (int j = 0; j < raw.rows; ++j) {
    const float* s = raw.ptr<float>(j);
    float* d = depth.ptr<float>(j);
    for (int i = 0; i < raw.cols; ++i) {
      float m = (invalid_code >= 0 && s[i] == invalid_code) ? 0.0f : s[i] / 1000.0f;
      if (m > 10 || m < 1e-3f) m = 0;
      d[i] = m;
    }
  }
  return depth;
}

void ZeroInvalid(cv::Mat* depth) {
  for (int j = 0; j < depth->rows; ++j) {
    float* d = depth->ptr<float>(j);
    for (int i = 0; i < depth->cols; ++i) {
      if (!std::isfinite(d[i]) || d[i] <= 0) d[i] = 0;
    }
  }
}

Intrinsics MakeK(double f, double cx, double cy) { return {f, 0, cx, 0, f, cy, 0, 0, 1}; }

void Crop(int l, int t, int w, int h, cv::Mat* rgb, cv::Mat* depth, Intrinsics* k) {
  const cv::Rect box(l, t, w, h);
  *rgb = (*rgb)(box).clone();
  *depth = (*depth)(box).clone();
  (*k)[2] -= l;
  (*k)[5] -= t;
}

// One view of a 3D-reconstruction dataset: decode, match the colour to the depth size (cv2.resize
// as upstream), crop-resize, preprocess for the network.
void AddReconView(const std::string& colour, cv::Mat depth, Intrinsics k, const Pose& pose,
                  const DatasetOptions& options, EvalScene* scene) {
  cv::Mat rgb = image::ReadRgb(colour);
  if (rgb.size() != depth.size()) cv::resize(rgb, rgb, depth.size());
  CropResizeView(options.size, options.patch_size, &rgb, &depth, &k);
  image::Image im = image::PreprocessRgb(rgb, {options.size, options.patch_size});
  if (im.width != rgb.cols || im.height != rgb.rows) {
    Fail(colour, ": the network input (", im.width, "x", im.height,
         ") would not match the evaluation crop (", rgb.cols, "x", rgb.rows, ")");
  }
  im.path = colour;
  scene->images.push_back(std::move(im));
  scene->sources.push_back(colour);
  scene->depths.push_back(depth);
  scene->intrinsics.push_back(k);
  scene->poses.push_back(pose);
}

std::vector<int> Keyframes(int frames, int stride, int max_views) {
  std::vector<int> out;
  for (int i = 0; i < frames; i += stride) out.push_back(i);
  if (max_views > 0 && static_cast<int>(out.size()) > max_views) out.resize(max_views);
  return out;
}

std::string FrameStem(const std::string& dir, int frame) {
  char name[32];
  std::snprintf(name, sizeof(name), "frame-%06d", frame);
  return (fs::path(dir) / name).string();
}

// ---- 7Scenes and the synthetic scenes ----

class SevenScenes : public Dataset {
 public:
  SevenScenes(DatasetKind kind, DatasetOptions o) : Dataset(kind, std::move(o)) {
    const std::string& root = options().root;
    if (options().split != "test" && options().split != "train") {
      Fail("split '", options().split, "': expected test or train");
    }
    const std::string split_file = options().split == "test" ? "TestSplit.txt" : "TrainSplit.txt";
    std::vector<std::string> all;
    for (const std::string& scene : SortedSubdirs(root)) {
      const fs::path split = fs::path(root) / scene / split_file;
      if (!fs::exists(split)) continue;
      std::istringstream lines(ReadFile(split.string()));
      std::string line;
      while (std::getline(lines, line)) {
        std::string digits;
        for (char c : line) {
          if (std::isdigit(static_cast<unsigned char>(c))) digits += c;
        }
        if (digits.empty()) continue;
        if (digits.size() < 2) digits.insert(0, 2 - digits.size(), '0');
        all.push_back(scene + "/seq-" + digits);
      }
    }
    if (all.empty()) {
      Fail(root, " has no ", DatasetName(kind), " scenes (no <scene>/", split_file, ")");
    }
    SetScenes(std::move(all));
  }

  EvalScene Load(size_t index) const override {
    EvalScene s;
    s.name = scenes().at(index);
    const std::string dir = (fs::path(options().root) / s.name).string();
    std::error_code ec;
    int frames = 0;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      if (e.path().filename().string().find("color") != std::string::npos) ++frames;
    }
    if (ec || frames == 0) Fail("no colour frames in ", dir);
    const bool synthetic = kind() == DatasetKind::kSynthetic;
    const int stride = options().keyframe_every > 0 ? options().keyframe_every
                       : synthetic                  ? 1
                                                    : 200;
    for (int f : Keyframes(frames, stride, options().max_views)) {
      const std::string stem = FrameStem(dir, f);
      // SimpleRecon's intrinsics for 7Scenes; the synthetic scenes store theirs.
      Intrinsics k = MakeK(525, 320, 240);
      if (synthetic) {
        const std::vector<double> v = ReadNumbers(stem + ".intrinsics.txt", 9);
        std::copy(v.begin(), v.end(), k.begin());
      }
      const Pose pose = ToPose(ReadNumbers(stem + ".pose.txt", 16));
      AddReconView(stem + ".color.png", ReadDepthPng(stem + ".depth.proj.png", 65535), k, pose,
                   options(), &s);
    }
    return s;
  }
};

// ---- Neural RGB-D ----

class Nrgbd : public Dataset {
 public:
  explicit Nrgbd(DatasetOptions o) : Dataset(DatasetKind::kNrgbd, std::move(o)) {
    std::vector<std::string> all;
    for (const std::string& scene : SortedSubdirs(options().root)) {
      if (fs::is_directory(fs::path(options().root) / scene / "images")) all.push_back(scene);
    }
    if (all.empty()) Fail(options().root, " has no NRGBD scenes (no <scene>/images/)");
    SetScenes(std::move(all));
  }

  EvalScene Load(size_t index) const override {
    EvalScene s;
    s.name = scenes().at(index);
    const fs::path dir = fs::path(options().root) / s.name;
    int frames = 0;
    std::error_code ec;
    for (auto it = fs::directory_iterator(dir / "images", ec);
         !ec && it != fs::directory_iterator(); it.increment(ec)) {
      ++frames;
    }
    if (frames < 2) Fail(dir.string(), "/images holds ", frames, " files; need at least 2");
    const int stride =
        std::min(options().keyframe_every > 0 ? options().keyframe_every : 500, frames / 2);
    const std::vector<Pose> poses = ReadPoses((dir / "poses.txt").string());
    for (int f : Keyframes(frames, stride, options().max_views)) {
      if (f >= static_cast<int>(poses.size())) {
        Fail((dir / "poses.txt").string(), " has ", poses.size(), " poses; frame ", f, " has none");
      }
      Pose pose = poses[f];
      for (int r = 0; r < 4; ++r) {  // OpenGL -> OpenCV camera axes: negate y and z columns
        pose[4 * r + 1] = -pose[4 * r + 1];
        pose[4 * r + 2] = -pose[4 * r + 2];
      }
      const std::string i = std::to_string(f);
      AddReconView((dir / "images" / ("img" + i + ".png")).string(),
                   ReadDepthPng((dir / "depth" / ("depth" + i + ".png")).string(), -1),
                   MakeK(554.2562584220408, 320, 240), pose, options(), &s);
    }
    return s;
  }

 private:
  // Four lines per frame; a frame whose first line says nan gets the identity (NRGBD.load_poses).
  static std::vector<Pose> ReadPoses(const std::string& path) {
    std::istringstream in(ReadFile(path));
    std::vector<std::string> lines;
    std::string line;
    while (std::getline(in, line)) lines.push_back(line);
    std::vector<Pose> poses;
    for (size_t i = 0; i + 4 <= lines.size(); i += 4) {
      if (lines[i].find("nan") != std::string::npos) {
        poses.push_back(IdentityPose());
        continue;
      }
      Pose p;
      for (int r = 0; r < 4; ++r) {
        std::istringstream row(lines[i + r]);
        for (int c = 0; c < 4; ++c) {
          if (!(row >> p[4 * r + c]) || !std::isfinite(p[4 * r + c])) {
            Fail(path, ": bad pose row at line ", i + r + 1);
          }
        }
      }
      poses.push_back(p);
    }
    return poses;
  }
};

// ---- RobustMVD: DTU and ETH3D ----

struct RmvdSample {
  std::string name, base, depth;
  std::vector<std::string> images;
  int key = 0;
};

// An attribute of an unpickled object (its BUILD state dict) or a dict entry.
const io::PickleValue* Attr(const io::PickleValue* v, const char* key) {
  if (v == nullptr) return nullptr;
  if (v->is(io::PickleKind::kObject) && v->state != nullptr) return v->state->Lookup(key);
  if (v->is(io::PickleKind::kDict)) return v->Lookup(key);
  return nullptr;
}

std::string StringAttr(const io::PickleValue* v, const char* key, const std::string& source) {
  const io::PickleValue* s = Attr(v, key);
  if (s == nullptr || !s->is(io::PickleKind::kString)) {
    Fail(source, ": sample attribute '", key, "' is missing or not a string");
  }
  return s->text;
}

std::vector<RmvdSample> ReadRmvdSamples(const std::string& path) {
  const std::string bytes = ReadFile(path);
  const io::Pickle pickle = io::Unpickle(bytes.data(), bytes.size(), path);
  const io::PickleValue& root = pickle.root();
  if (!root.is(io::PickleKind::kList)) Fail(path, ": not an rmvd sample list (a list expected)");
  std::vector<RmvdSample> samples;
  for (const io::PickleValue* item : root.items) {
    RmvdSample s;
    s.name = StringAttr(item, "name", path);
    s.base = StringAttr(item, "base", path);
    const io::PickleValue* data = Attr(item, "data");
    const io::PickleValue* images = Attr(data, "images");
    if (images == nullptr || !images->is(io::PickleKind::kList) || images->items.empty()) {
      Fail(path, ": sample ", s.name, " has no image list");
    }
    for (const io::PickleValue* im : images->items)
      s.images.push_back(StringAttr(im, "path", path));
    s.depth = StringAttr(Attr(data, "depth"), "path", path);
    const io::PickleValue* key = Attr(data, "keyview_idx");
    if (key != nullptr) {
      if (!key->is(io::PickleKind::kInt) || key->integer < 0 ||
          key->integer >= static_cast<int64_t>(s.images.size())) {
        Fail(path, ": sample ", s.name, " has a bad keyview_idx");
      }
      s.key = static_cast<int>(key->integer);
    }
    samples.push_back(std::move(s));
  }
  if (samples.empty()) Fail(path, ": the sample list is empty");
  return samples;
}

class Rmvd : public Dataset {
 public:
  Rmvd(DatasetKind kind, DatasetOptions o) : Dataset(kind, std::move(o)) {
    std::string list = options().sample_list;
    if (list.empty()) {
      list = (fs::path(options().root) / (DatasetName(kind) + ".robustmvd.mvd.pickle")).string();
    }
    if (!fs::exists(list)) {
      Fail("no sample list ", list, " (copy rmvd/data/sample_lists/", DatasetName(kind),
           ".robustmvd.mvd.pickle from RobustMVD there or pass --sample-list)");
    }
    samples_ = ReadRmvdSamples(list);
    std::vector<std::string> all;
    for (const RmvdSample& s : samples_) all.push_back(s.name);
    SetScenes(std::move(all));
  }

  EvalScene Load(size_t index) const override {
    const std::string& name = scenes().at(index);
    const RmvdSample& sample = *std::find_if(samples_.begin(), samples_.end(),
                                             [&](const RmvdSample& s) { return s.name == name; });
    EvalScene s;
    s.name = name;
    const fs::path base = fs::path(options().root) / sample.base;
    // The key view, then the source views in the sample's order (rmvd's "nearest" ordering).
    std::vector<int> views = {sample.key};
    for (int i = 0; i < static_cast<int>(sample.images.size()); ++i) {
      if (i != sample.key) views.push_back(i);
    }
    if (options().max_views > 0 && static_cast<int>(views.size()) > options().max_views) {
      views.resize(std::max(2, options().max_views));
    }
    std::sort(views.begin() + 1, views.end());
    for (int v : views) {
      const std::string path = (base / sample.images[v]).string();
      s.images.push_back(image::LoadImage(path, {options().size, options().patch_size}));
      s.sources.push_back(path);
    }
    s.key_view = 0;
    const std::string depth_path = (base / sample.depth).string();
    const image::Image& key = s.images[0];
    if (kind() == DatasetKind::kDtu) {
      s.key_depth = ReadPfm(depth_path) / 1000.0;  // millimetres
    } else {
      s.key_depth = ReadRawDepth(depth_path, key.original_width, key.original_height);
    }
    ZeroInvalid(&s.key_depth);
    return s;
  }

 private:
  // ETH3D: raw little-endian float32, the size of the (distorted-name) image it belongs to.
  static cv::Mat ReadRawDepth(const std::string& path, int width, int height) {
    const std::string bytes = ReadFile(path);
    const size_t expected = static_cast<size_t>(width) * static_cast<size_t>(height) * 4;
    if (bytes.size() != expected) {
      Fail(path, ": ", bytes.size(), " bytes, expected ", expected, " (", width, "x", height,
           " float32)");
    }
    cv::Mat d(height, width, CV_32FC1);
    std::memcpy(d.data, bytes.data(), expected);
    return d;
  }

  std::vector<RmvdSample> samples_;
};

}  // namespace

DatasetKind ParseDatasetKind(const std::string& name) {
  if (name == "7scenes") return DatasetKind::kSevenScenes;
  if (name == "nrgbd") return DatasetKind::kNrgbd;
  if (name == "synthetic") return DatasetKind::kSynthetic;
  if (name == "dtu") return DatasetKind::kDtu;
  if (name == "eth3d") return DatasetKind::kEth3d;
  Fail("unknown dataset '", name, "' (expected 7scenes, nrgbd, dtu, eth3d or synthetic)");
}

std::string DatasetName(DatasetKind kind) {
  switch (kind) {
    case DatasetKind::kSevenScenes:
      return "7scenes";
    case DatasetKind::kNrgbd:
      return "nrgbd";
    case DatasetKind::kSynthetic:
      return "synthetic";
    case DatasetKind::kDtu:
      return "dtu";
    case DatasetKind::kEth3d:
      return "eth3d";
  }
  return "";
}

bool IsDepthBenchmark(DatasetKind kind) {
  return kind == DatasetKind::kDtu || kind == DatasetKind::kEth3d;
}

Dataset::Dataset(DatasetKind kind, DatasetOptions options)
    : kind_(kind), options_(std::move(options)) {}

void Dataset::SetScenes(std::vector<std::string> all) {
  if (options_.scenes.empty()) {
    scenes_ = std::move(all);
    return;
  }
  for (const std::string& want : options_.scenes) {
    bool found = false;
    for (const std::string& s : all) {
      const bool match = s == want || s.substr(0, s.find('/')) == want;
      if (match && std::find(scenes_.begin(), scenes_.end(), s) == scenes_.end()) {
        scenes_.push_back(s);
      }
      found = found || match;
    }
    if (!found) Fail("no scene '", want, "' in ", options_.root);
  }
}

std::unique_ptr<Dataset> Dataset::Open(DatasetKind kind, const DatasetOptions& options) {
  switch (kind) {
    case DatasetKind::kSevenScenes:
    case DatasetKind::kSynthetic:
      return std::make_unique<SevenScenes>(kind, options);
    case DatasetKind::kNrgbd:
      return std::make_unique<Nrgbd>(options);
    case DatasetKind::kDtu:
    case DatasetKind::kEth3d:
      return std::make_unique<Rmvd>(kind, options);
  }
  Fail("unknown dataset kind");
}

void CropResizeView(int size, int patch_size, cv::Mat* rgb, cv::Mat* depth, Intrinsics* k) {
  if (rgb->size() != depth->size()) Fail("colour and depth sizes differ");
  if (size <= 0 || patch_size <= 0)
    Fail("network input size ", size, " / patch ", patch_size, ": not set (ModelConfig::Input)");
  // Test3R's 224 evaluation crops 224x224 out of its 512x384 views.
  const model::InputSize input{size, patch_size};
  const bool square = input.square_crop();
  const int target_w = square ? 512 : size;
  const int target_h = square ? 384 : input.LandscapeHeight();
  // Crop centred on the (rounded, half to even like numpy) principal point.
  const int cx = static_cast<int>(std::nearbyint((*k)[2]));
  const int cy = static_cast<int>(std::nearbyint((*k)[5]));
  const int mx = std::min(cx, rgb->cols - cx), my = std::min(cy, rgb->rows - cy);
  if (!(mx > rgb->cols / 5.0) || !(my > rgb->rows / 5.0)) {
    Fail("principal point (", (*k)[2], ", ", (*k)[5], ") too close to the border of a ", rgb->cols,
         "x", rgb->rows, " image");
  }
  Crop(cx - mx, cy - my, 2 * mx, 2 * my, rgb, depth, k);
  const int w = rgb->cols, h = rgb->rows;
  int res_w = target_w, res_h = target_h;
  if (h > 1.1 * w) std::swap(res_w, res_h);  // portrait

  // rescale_image_depthmap: the smallest size covering the resolution, then the intrinsics of
  // that rescale in COLMAP's pixel-corner convention.
  const double scale =
      std::max(static_cast<double>(res_w) / w, static_cast<double>(res_h) / h) + 1e-8;
  const int out_w = static_cast<int>(std::floor(w * scale));
  const int out_h = static_cast<int>(std::floor(h * scale));
  *rgb = image::ResizePil(
      *rgb, out_w, out_h,
      scale < 1 ? image::ResampleFilter::kLanczos : image::ResampleFilter::kBicubic);
  cv::resize(*depth, *depth, cv::Size(out_w, out_h), 0, 0, cv::INTER_NEAREST);
  Intrinsics& K = *k;
  const double off_x = 0.5 * (w * scale - out_w), off_y = 0.5 * (h * scale - out_h);
  K[0] *= scale;
  K[1] *= scale;
  K[2] = (K[2] + 0.5) * scale - off_x - 0.5;
  K[4] *= scale;
  K[5] = (K[5] + 0.5) * scale - off_y - 0.5;
  // camera_matrix_of_crop + bbox_from_intrinsics_in_out: a centred crop to the resolution.
  const int l = static_cast<int>(std::nearbyint(0.5 * (out_w - res_w)));
  const int t = static_cast<int>(std::nearbyint(0.5 * (out_h - res_h)));
  Crop(l, t, res_w, res_h, rgb, depth, k);
  if (square) Crop(rgb->cols / 2 - size / 2, rgb->rows / 2 - size / 2, size, size, rgb, depth, k);
}

cv::Mat ReadPfm(const std::string& path) {
  const std::string bytes = ReadFile(path);
  size_t pos = 0;
  auto line = [&]() {
    const size_t end = bytes.find('\n', pos);
    if (end == std::string::npos || end - pos > 256) Fail(path, ": truncated PFM header");
    std::string l = bytes.substr(pos, end - pos);
    pos = end + 1;
    return l;
  };
  std::string magic = line();
  while (!magic.empty() && std::isspace(static_cast<unsigned char>(magic.back()))) magic.pop_back();
  if (magic == "PF") Fail(path, ": a colour PFM, expected a grey (Pf) depth map");
  if (magic != "Pf") Fail(path, ": not a PFM file");
  std::istringstream dims(line()), scale_line(line());
  long long w = 0, h = 0;
  double scale = 0;
  if (!(dims >> w >> h) || w <= 0 || h <= 0 || w > 100000 || h > 100000 || !(scale_line >> scale) ||
      scale == 0 || !std::isfinite(scale)) {
    Fail(path, ": bad PFM header");
  }
  const size_t n = static_cast<size_t>(w) * static_cast<size_t>(h);
  if (bytes.size() - pos != 4 * n) {
    Fail(path, ": ", bytes.size() - pos, " bytes of PFM data, expected ", 4 * n);
  }
  cv::Mat out(static_cast<int>(h), static_cast<int>(w), CV_32FC1);
  const bool little = scale < 0;
  for (long long r = 0; r < h; ++r) {
    float* row = out.ptr<float>(static_cast<int>(h - 1 - r));  // stored bottom-up
    for (long long c = 0; c < w; ++c) {
      unsigned char b[4];
      std::memcpy(b, bytes.data() + pos + 4 * (r * w + c), 4);
      if (!little) std::swap(b[0], b[3]), std::swap(b[1], b[2]);
      std::memcpy(&row[c], b, 4);
    }
  }
  return out;
}

std::string PfmBytes(const cv::Mat& image) {
  if (image.type() != CV_32FC1) Fail("PfmBytes needs a CV_32FC1 image");
  std::string out =
      "Pf\n" + std::to_string(image.cols) + " " + std::to_string(image.rows) + "\n-1.0\n";
  for (int r = image.rows - 1; r >= 0; --r) {
    out.append(reinterpret_cast<const char*>(image.ptr<float>(r)), 4 * image.cols);
  }
  return out;
}

void DepthToWorld(const cv::Mat& depth, const Intrinsics& k, const Pose& c2w,
                  std::vector<float>* points, std::vector<uint8_t>* valid) {
  const size_t n = depth.total();
  points->resize(3 * n);
  valid->resize(n);
  size_t idx = 0;
  for (int v = 0; v < depth.rows; ++v) {
    const float* d = depth.ptr<float>(v);
    for (int u = 0; u < depth.cols; ++u, ++idx) {
      const double z = d[u];
      const Point3 cam{(u - k[2]) * z / k[0], (v - k[5]) * z / k[4], z};
      const Point3 w = Transform(c2w, cam);
      for (int c = 0; c < 3; ++c) (*points)[3 * idx + c] = static_cast<float>(w[c]);
      (*valid)[idx] = z > 0;
    }
  }
}

}  // namespace test3r::eval
