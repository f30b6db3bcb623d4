#include "test3r/eval/runner.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "test3r/io/json.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/memory.h"
#include "test3r/util/progress.h"

namespace fs = std::filesystem;

namespace test3r::eval {

namespace {

nlohmann::json TableMetricsJson(const ReconstructionMetrics& m) {
  nlohmann::json j;
  const auto values = m.TableMetrics();
  for (size_t k = 0; k < values.size(); ++k)
    j[ReconstructionMetrics::kTableMetricNames[k]] = values[k];
  return j;
}

std::string TableMetricsCsvHeader() {
  std::string header;
  for (const char* name : ReconstructionMetrics::kTableMetricNames)
    header += (header.empty() ? "" : ",") + std::string(name);
  return header;
}

// depth_abs_rel, ... for the prediction and constant_depth_abs_rel, ... for the reference.
nlohmann::json ViewDepthJson(const ViewDepthMetrics& predicted, const ViewDepthMetrics& constant) {
  nlohmann::json j;
  const auto p = predicted.Values(), c = constant.Values();
  for (size_t k = 0; k < p.size(); ++k) {
    j[ViewDepthMetrics::kNames[k]] = p[k];
    j[std::string("constant_") + ViewDepthMetrics::kNames[k]] = c[k];
  }
  j["depth_pixels"] = predicted.pixels;
  j["constant_depth_pixels"] = constant.pixels;
  return j;
}

std::string ViewDepthCsvHeader() {
  std::string header;
  for (const char* prefix : {"", "constant_"}) {
    for (const char* name : ViewDepthMetrics::kNames) header += "," + std::string(prefix) + name;
  }
  return header;
}

at::Tensor Cpu(const at::Tensor& t) { return t.detach().to(at::kCPU, at::kFloat).contiguous(); }

Pose PoseOf(const at::Tensor& t4x4) {
  const at::Tensor p = t4x4.detach().to(at::kCPU, at::kDouble).contiguous();
  Pose out;
  std::copy(p.data_ptr<double>(), p.data_ptr<double>() + 16, out.begin());
  return out;
}

// A general 4x4 inverse: the first predicted pose is rigid for the optimiser but need not be for
// other reconstruction functions.
Pose Inverse(const Pose& m) {
  const at::Tensor t = at::from_blob(const_cast<double*>(m.data()), {4, 4}, at::kDouble);
  return PoseOf(at::inverse(t));
}

std::string SafeName(const std::string& scene) {
  std::string s = scene;
  for (char& c : s) {
    if (c == '/' || c == '\\' || c == ' ') c = '_';
  }
  return s;
}

std::vector<float> DepthValues(const cv::Mat& depth) {
  std::vector<float> v;
  v.reserve(depth.total());
  for (int y = 0; y < depth.rows; ++y) {
    const float* row = depth.ptr<float>(y);
    v.insert(v.end(), row, row + depth.cols);
  }
  return v;
}

// View i's predicted depth at the ground truth's pixels: the scene's depth map, or, for
// reconstruction functions that give none, z of its world points (pts, [H, W, 3] float on the
// CPU) in its predicted camera.
std::vector<float> PredictedDepth(const align::Scene& pred, size_t i, const at::Tensor& pts,
                                  const cv::Mat& gt_depth) {
  if (i < pred.depthmaps.size() && pred.depthmaps[i].defined()) {
    const at::Tensor d = Cpu(pred.depthmaps[i]);
    if (d.dim() != 2 || d.size(0) != gt_depth.rows || d.size(1) != gt_depth.cols) {
      Fail("view ", i, ": predicted depth ", d.sizes(), " for a ", gt_depth.cols, "x",
           gt_depth.rows, " ground truth");
    }
    return std::vector<float>(d.data_ptr<float>(), d.data_ptr<float>() + d.numel());
  }
  const Pose to_cam = Inverse(PoseOf(pred.poses_c2w[i]));
  const float* p = pts.data_ptr<float>();
  std::vector<float> z(pts.numel() / 3);
  for (size_t k = 0; k < z.size(); ++k) {
    z[k] = static_cast<float>(Transform(to_cam, {p[3 * k], p[3 * k + 1], p[3 * k + 2]})[2]);
  }
  return z;
}

SceneResult ScoreReconstruction(const EvalScene& truth, const align::Scene& pred,
                                const EvalOptions& options) {
  const size_t n = truth.images.size();
  if (pred.pts3d.size() != n || pred.poses_c2w.size(0) != static_cast<int64_t>(n)) {
    Fail("the reconstruction has ", pred.pts3d.size(), " views for ", n, " images");
  }
  const Pose to_pred_cam1 = Inverse(PoseOf(pred.poses_c2w[0]));
  const Pose to_gt_cam1 = Inverse(truth.poses[0]);
  std::vector<float> pred_cam1, gt_cam1, world;
  std::vector<uint8_t> valid, view_valid;
  std::vector<ViewDepthMetrics> view_depths, constant_depths;
  for (size_t i = 0; i < n; ++i) {
    const cv::Mat& depth = truth.depths[i];
    const at::Tensor pts = Cpu(pred.pts3d[i]);
    if (pts.dim() != 3 || pts.size(0) != depth.rows || pts.size(1) != depth.cols ||
        pts.size(2) != 3) {
      Fail("view ", i, ": predicted points ", pts.sizes(), " for a ", depth.cols, "x", depth.rows,
           " ground truth");
    }
    const float* p = pts.data_ptr<float>();
    for (int64_t k = 0; k < pts.numel() / 3; ++k) {
      const Point3 q = Transform(to_pred_cam1, {p[3 * k], p[3 * k + 1], p[3 * k + 2]});
      for (int c = 0; c < 3; ++c) pred_cam1.push_back(static_cast<float>(q[c]));
    }
    DepthToWorld(depth, truth.intrinsics[i], truth.poses[i], &world, &view_valid);
    for (size_t k = 0; k < view_valid.size(); ++k) {
      const Point3 q = Transform(to_gt_cam1, {world[3 * k], world[3 * k + 1], world[3 * k + 2]});
      for (int c = 0; c < 3; ++c) gt_cam1.push_back(static_cast<float>(q[c]));
    }
    valid.insert(valid.end(), view_valid.begin(), view_valid.end());

    const std::vector<float> gt_depth = DepthValues(depth);
    view_depths.push_back(EvaluateViewDepth(PredictedDepth(pred, i, pts, depth), gt_depth));
    // Any constant is median-scaled to the ground truth's median.
    constant_depths.push_back(EvaluateViewDepth(std::vector<float>(gt_depth.size(), 1), gt_depth));
  }
  const NormalizedClouds clouds = NormalizeScaleShift(pred_cam1, gt_cam1, valid, truth.poses[0]);
  SceneResult r;
  r.reconstruction = EvaluateReconstruction(clouds.pred, clouds.gt, options.reconstruction);
  r.view_depth = MeanViewDepth(view_depths);
  r.constant_depth = MeanViewDepth(constant_depths);
  return r;
}

SceneResult ScoreDepth(const EvalScene& truth, const align::Scene& pred,
                       const EvalOptions& options) {
  const int key = truth.key_view;
  if (key < 0 || key >= static_cast<int>(pred.depthmaps.size())) {
    Fail("the reconstruction has no depth map for key view ", key);
  }
  const at::Tensor d = Cpu(pred.depthmaps[key]);
  const image::Image& im = truth.images[key];
  if (d.dim() != 2 || d.size(0) != im.height || d.size(1) != im.width) {
    Fail("key-view depth ", d.sizes(), " for a ", im.width, "x", im.height, " network input");
  }
  // Nearest neighbour from the network grid to the ground truth's pixels (RobustMVD resizes its
  // prediction to the ground truth's size with order-0 interpolation), through the original
  // image's pixels when the ground truth has another size.
  const cv::Mat& gt = truth.key_depth;
  if (gt.empty() || im.original_width <= 0 || im.original_height <= 0) {
    Fail("no key-view ground truth or original image size");
  }
  const double gx = static_cast<double>(im.original_width) / gt.cols;
  const double gy = static_cast<double>(im.original_height) / gt.rows;
  const float* dp = d.data_ptr<float>();
  std::vector<int> col(gt.cols, -1), row(gt.rows, -1);
  for (int x = 0; x < gt.cols; ++x) {
    const int c = static_cast<int>(std::floor((x + 0.5) * gx * im.scale_x - im.crop_x));
    if (c >= 0 && c < im.width) col[x] = c;
  }
  for (int y = 0; y < gt.rows; ++y) {
    const int r = static_cast<int>(std::floor((y + 0.5) * gy * im.scale_y - im.crop_y));
    if (r >= 0 && r < im.height) row[y] = r;
  }
  std::vector<float> pred_full(gt.total(), 0.0f), gt_full(gt.total());
  std::vector<uint8_t> inside(gt.total(), 0);
  for (int y = 0; y < gt.rows; ++y) {
    const float* g = gt.ptr<float>(y);
    for (int x = 0; x < gt.cols; ++x) {
      const size_t k = static_cast<size_t>(y) * gt.cols + x;
      gt_full[k] = g[x];
      if (row[y] >= 0 && col[x] >= 0) {
        pred_full[k] = dp[static_cast<size_t>(row[y]) * im.width + col[x]];
        inside[k] = 1;
      }
    }
  }
  SceneResult r;
  r.depth = EvaluateDepth(pred_full, gt_full, inside, options.depth);
  return r;
}

// Every field the tables use; ParseSceneRecord reads them all back.
nlohmann::json SceneJson(DatasetKind kind, const SceneResult& r) {
  nlohmann::json j = {
      {"dataset", DatasetName(kind)}, {"scene", r.scene}, {"ok", r.ok}, {"views", r.views}};
  if (!r.ok) {
    j["error"] = r.error;
    return j;
  }
  if (IsDepthBenchmark(kind)) {
    const DepthMetrics& m = r.depth;
    j.update({{"absrel", m.absrel},
              {"inliers103", m.inlier_ratio},
              {"scale", m.scale},
              {"pixels", m.pixels}});
  } else {
    const ReconstructionMetrics& m = r.reconstruction;
    j.update(TableMetricsJson(m));
    j.update(ViewDepthJson(r.view_depth, r.constant_depth));
    j.update({{"icp_fitness", m.icp_fitness},
              {"icp_inlier_rmse", m.icp_inlier_rmse},
              {"icp_transformation", m.icp_transform},
              {"pred_points", m.pred_points},
              {"gt_points", m.gt_points}});
  }
  return j;
}

// The inverse of SceneJson; nlohmann exceptions for missing keys or wrong types.
// Written JSON holds no NaN or Infinity: a metric that could not be computed is null.
double NumberOrNaN(const nlohmann::json& j, const std::string& key) {
  const nlohmann::json& v = j.at(key);
  return v.is_null() ? std::numeric_limits<double>::quiet_NaN() : v.get<double>();
}

SceneResult SceneFromJson(DatasetKind kind, const nlohmann::json& j) {
  SceneResult r;
  r.scene = j.at("scene").get<std::string>();
  r.ok = j.at("ok").get<bool>();
  r.views = j.at("views").get<int>();
  if (!r.ok) {
    r.error = j.at("error").get<std::string>();
    return r;
  }
  if (IsDepthBenchmark(kind)) {
    DepthMetrics& m = r.depth;
    m.absrel = NumberOrNaN(j, "absrel");
    m.inlier_ratio = NumberOrNaN(j, "inliers103");
    m.scale = NumberOrNaN(j, "scale");
    m.pixels = j.at("pixels").get<size_t>();
  } else {
    ReconstructionMetrics& m = r.reconstruction;
    const auto values = m.TableMetrics();
    for (size_t k = 0; k < values.size(); ++k)
      *values[k] = NumberOrNaN(j, ReconstructionMetrics::kTableMetricNames[k]);
    m.icp_fitness = NumberOrNaN(j, "icp_fitness");
    m.icp_inlier_rmse = NumberOrNaN(j, "icp_inlier_rmse");
    m.icp_transform = j.at("icp_transformation").get<Pose>();
    m.pred_points = j.at("pred_points").get<size_t>();
    m.gt_points = j.at("gt_points").get<size_t>();
    for (auto [metrics, prefix] :
         {std::pair{&r.view_depth, ""}, {&r.constant_depth, "constant_"}}) {
      double* values[] = {&metrics->abs_rel, &metrics->delta_1_25, &metrics->tau_1_03};
      for (size_t k = 0; k < ViewDepthMetrics::kNumMetrics; ++k)
        *values[k] = NumberOrNaN(j, prefix + std::string(ViewDepthMetrics::kNames[k]));
      metrics->pixels = j.at(prefix + std::string("depth_pixels")).get<size_t>();
    }
  }
  return r;
}

// JSON numbers in a fixed text form: settings compare equal after a round trip through a file.
std::string SettingText(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.15g", v);  // the shortest form that reads back as v
  if (std::strtod(buf, nullptr) != v) std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

std::string Fixed(double v, int precision) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", precision, v);
  return buf;
}

std::string TableName(DatasetKind kind) {
  switch (kind) {
    case DatasetKind::kSevenScenes:
      return "7Scenes";
    case DatasetKind::kNrgbd:
      return "NRGBD";
    case DatasetKind::kSynthetic:
      return "Synthetic";
    case DatasetKind::kDtu:
      return "DTU";
    case DatasetKind::kEth3d:
      return "ETH3D";
  }
  return "";
}

std::string Cell(double v, int precision, int width) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%-*.*f", width, precision, v);
  return buf;
}

std::string Pad(const std::string& s, size_t width) {
  return s.size() >= width ? s + " " : s + std::string(width - s.size(), ' ');
}

void Summarise(EvalSummary* s) {
  s->succeeded = 0;
  for (const SceneResult& r : s->scenes) s->succeeded += r.ok ? 1 : 0;
  ReconstructionMetrics& m = s->reconstruction;
  m = ReconstructionMetrics();
  double rel = 0, tau = 0;
  int rel_n = 0, tau_n = 0;
  for (const SceneResult& r : s->scenes) {
    if (!r.ok) continue;
    const auto sums = m.TableMetrics();
    const auto values = r.reconstruction.TableMetrics();
    for (size_t k = 0; k < sums.size(); ++k) *sums[k] += values[k];
    if (std::isfinite(r.depth.absrel)) rel += r.depth.absrel, ++rel_n;
    if (std::isfinite(r.depth.inlier_ratio)) tau += r.depth.inlier_ratio, ++tau_n;
  }
  const double n = s->succeeded > 0 ? s->succeeded : std::nan("");
  for (double* v : m.TableMetrics()) *v /= n;
  std::vector<ViewDepthMetrics> view_depths, constant_depths;
  for (const SceneResult& r : s->scenes) {
    if (!r.ok) continue;
    view_depths.push_back(r.view_depth);
    constant_depths.push_back(r.constant_depth);
  }
  s->view_depth = MeanViewDepth(view_depths);
  s->constant_depth = MeanViewDepth(constant_depths);
  s->depth = DepthMetrics();
  s->depth.absrel = rel_n > 0 ? rel / rel_n : std::nan("");
  s->depth.inlier_ratio = tau_n > 0 ? tau / tau_n : std::nan("");
}

}  // namespace

SceneResult ScoreScene(DatasetKind kind, const EvalScene& truth, const align::Scene& prediction,
                       const EvalOptions& options) {
  SceneResult r = IsDepthBenchmark(kind) ? ScoreDepth(truth, prediction, options)
                                         : ScoreReconstruction(truth, prediction, options);
  r.scene = truth.name;
  r.views = static_cast<int>(truth.images.size());
  r.ok = true;
  return r;
}

Shard ParseShard(const std::string& text) {
  const size_t slash = text.find('/');
  auto whole = [](const std::string& part) {
    return !part.empty() && part.size() <= 9 &&
           std::all_of(part.begin(), part.end(), [](char c) { return c >= '0' && c <= '9'; });
  };
  if (slash == std::string::npos || !whole(text.substr(0, slash)) || !whole(text.substr(slash + 1)))
    FailOption("shard", text, "expected K/N with whole numbers 0 <= K < N");
  const Shard shard{std::stoi(text.substr(0, slash)), std::stoi(text.substr(slash + 1))};
  if (shard.count < 1) FailOption("shard", text, "N must be at least 1");
  if (shard.index >= shard.count) FailOption("shard", text, "K must be in [0, N)");
  return shard;
}

std::vector<int> ShardScenes(int total, const Shard& shard) {
  if (shard.count < 1 || shard.index < 0 || shard.index >= shard.count)
    FailOption("shard", std::to_string(shard.index) + "/" + std::to_string(shard.count),
               "K must be in [0, N)");
  std::vector<int> indices;
  for (int i = shard.index; i < total; i += shard.count) indices.push_back(i);
  return indices;
}

nlohmann::json RunSettings(const EvalOptions& o) {
  nlohmann::json s = o.settings.is_object() ? o.settings : nlohmann::json::object();
  const DatasetOptions& d = o.data;
  const ReconstructionOptions& r = o.reconstruction;
  const DepthOptions& m = o.depth;
  s.update({{"dataset", DatasetName(o.dataset)},
            {"method", o.method},
            {"data.size", d.size},
            {"data.patch_size", d.patch_size},
            {"data.max_views", d.max_views},
            {"data.keyframe_every", d.keyframe_every},
            {"data.split", d.split}});
  if (IsDepthBenchmark(o.dataset)) {
    s.update({{"depth.median_alignment", m.median_alignment},
              {"depth.clip_min", SettingText(m.clip_min)},
              {"depth.clip_max", SettingText(m.clip_max)},
              {"depth.inlier_threshold", SettingText(m.inlier_threshold)}});
  } else {
    s.update({{"icp", r.icp},
              {"icp.threshold", SettingText(r.icp_threshold)},
              {"icp.max_iteration", r.icp_max_iteration},
              {"icp.relative_fitness", SettingText(r.icp_relative_fitness)},
              {"icp.relative_rmse", SettingText(r.icp_relative_rmse)},
              {"normal_knn", r.normal_knn}});
  }
  return s;
}

std::string SceneFileName(const std::string& scene) { return SafeName(scene) + ".json"; }

std::string SceneRecordJson(DatasetKind kind, const SceneResult& result,
                            const nlohmann::json& settings) {
  nlohmann::json j = SceneJson(kind, result);
  j["settings"] = settings;
  return io::DumpJson(j) + "\n";
}

std::optional<SceneResult> ParseSceneRecord(const std::string& text, DatasetKind kind,
                                            const std::string& scene,
                                            const nlohmann::json& settings, std::string* why) {
  std::string problem;
  std::optional<SceneResult> result;
  try {
    const nlohmann::json j = io::ParseJsonWithInfinity(text, "");
    if (!j.is_object()) {
      problem = "not a JSON object";
    } else if (j.value("dataset", std::string()) != DatasetName(kind)) {
      problem = "not a " + DatasetName(kind) + " result";
    } else if (j.value("scene", std::string()) != scene) {
      problem = "the result of another scene";
    } else if (!j.contains("settings") || j.at("settings") != settings) {
      std::string key;
      const nlohmann::json theirs = j.value("settings", nlohmann::json::object());
      for (const auto& [k, v] : settings.items()) {
        if (!theirs.contains(k) || theirs.at(k) != v) {
          key = k;
          break;
        }
      }
      if (key.empty() && theirs.is_object()) {
        for (const auto& item : theirs.items()) {
          if (!settings.contains(item.key())) key = item.key();
          if (!key.empty()) break;
        }
      }
      problem = "from other settings" + (key.empty() ? "" : " (" + key + ")");
    } else {
      result = SceneFromJson(kind, j);
    }
  } catch (const std::exception& e) {
    problem = std::string("incomplete or not JSON: ") + e.what();
    problem = problem.substr(0, problem.find('\n'));
  }
  if (why != nullptr) *why = problem;
  return result;
}

EvalSummary Summarize(DatasetKind kind, const std::string& method,
                      std::vector<SceneResult> scenes) {
  EvalSummary summary;
  summary.dataset = kind;
  summary.method = method;
  summary.scenes = std::move(scenes);
  Summarise(&summary);
  return summary;
}

EvalSummary RunEvaluation(const EvalOptions& options, const ReconstructFn& reconstruct,
                          const SceneProgress& progress) {
  const std::unique_ptr<Dataset> dataset = Dataset::Open(options.dataset, options.data);
  const nlohmann::json settings = RunSettings(options);
  const fs::path out = options.out_dir.empty()
                           ? fs::path()
                           : fs::path(options.out_dir) / DatasetName(options.dataset);
  const int total = static_cast<int>(dataset->scenes().size());
  const std::vector<int> indices = ShardScenes(total, options.shard);
  if (!out.empty()) {
    std::error_code ec;
    fs::create_directories(out / "scenes", ec);
    if (ec) Fail("cannot create ", (out / "scenes").string(), ": ", ec.message());
    const nlohmann::json run = {
        {"dataset", DatasetName(options.dataset)},
        {"method", options.method},
        {"settings", settings},
        {"shard", std::to_string(options.shard.index) + "/" + std::to_string(options.shard.count)},
        {"scenes", dataset->scenes()}};
    WriteFileAtomic((out / "run.json").string(), io::DumpJson(run) + "\n");
  }
  std::vector<SceneResult> results;
  std::ostringstream timings;
  timings << kTimingsCsvHeader;
  const int count = static_cast<int>(indices.size());
  for (int k = 0; k < count; ++k) {
    const int i = indices[k];
    const std::string& name = dataset->scenes()[i];
    const fs::path file = out.empty() ? fs::path() : out / "scenes" / SceneFileName(name);
    if (progress) progress(k, count, name, nullptr);
    std::string rerun_reason;
    if (options.resume && !file.empty() && fs::exists(file)) {
      std::optional<SceneResult> done =
          ParseSceneRecord(ReadFile(file.string()), options.dataset, name, settings, &rerun_reason);
      if (done) {
        done->resumed = true;
        results.push_back(*done);
        timings << name << ",skipped (done),," << Fixed(CurrentResidentMemoryMb(), 1) << "\n";
        WriteFileAtomic((out / "timings.csv").string(), timings.str());
        if (progress) progress(k + 1, count, name, &results.back());
        continue;
      }
    }
    const auto start = std::chrono::steady_clock::now();
    SceneResult r;
    int views = 0;
    try {
      const EvalScene truth = dataset->Load(i);
      views = static_cast<int>(truth.images.size());
      const SceneContext context{options.dataset, name, i, total};
      const align::Scene pred = reconstruct(truth.images, context);
      r = ScoreScene(options.dataset, truth, pred, options);
    } catch (const std::exception& e) {
      r = SceneResult();
      r.ok = false;
      r.error = e.what();
      r.error = r.error.substr(0, r.error.find('\n'));  // LibTorch messages carry backtraces
    }
    r.scene = name;
    r.views = views;
    // The tables are built from what the file holds, so that a fresh, a resumed and a merged run
    // give the same bytes.
    const std::string record = SceneRecordJson(options.dataset, r, settings);
    SceneResult stored = SceneFromJson(options.dataset, io::ParseJsonWithInfinity(record, ""));
    stored.seconds = SecondsSince(start);
    stored.rerun_reason = rerun_reason;
    results.push_back(stored);
    if (!out.empty()) {
      WriteFileAtomic(file.string(), record);
      timings << name << ",run," << Fixed(stored.seconds, 3) << ","
              << Fixed(CurrentResidentMemoryMb(), 1) << "\n";
      WriteFileAtomic((out / "timings.csv").string(), timings.str());
    }
    if (progress) progress(k + 1, count, name, &results.back());
  }
  EvalSummary summary = Summarize(options.dataset, options.method, std::move(results));
  if (!out.empty()) WriteSummary(summary, options.out_dir);
  return summary;
}

std::string FormatTable(const EvalSummary& s) {
  const bool depth = IsDepthBenchmark(s.dataset);
  // Table 1 has a "constant depth" row.
  const size_t w0 = std::max<size_t>(depth ? 12 : 16, s.method.size() + 2);
  const int w = 8;
  std::ostringstream t;
  const std::string count =
      " (" + std::to_string(s.succeeded) + "/" + std::to_string(s.scenes.size()) + " scenes)";
  if (!depth) {
    const ReconstructionMetrics& m = s.reconstruction;
    auto depth_cells = [&](const ViewDepthMetrics& d) {
      return Cell(d.abs_rel, 3, w) + Cell(d.delta_1_25, 3, w) + Cell(d.tau_1_03, 3, 0);
    };
    t << "3D reconstruction (Table 1 layout)\n"
      << Pad("", w0) << TableName(s.dataset) << count << "\n"
      << Pad("", w0) << Pad("Acc", 2 * w) << Pad("Comp", 2 * w) << Pad("NC", 2 * w)
      << "Depth (median-scaled per view)\n"
      << Pad("Method", w0) << Pad("Mean", w) << Pad("Med.", w) << Pad("Mean", w) << Pad("Med.", w)
      << Pad("Mean", w) << Pad("Med.", w) << Pad("AbsRel", w) << Pad("d<1.25", w) << "d<1.03\n"
      << Pad(s.method, w0) << Cell(m.acc, 3, w) << Cell(m.acc_med, 3, w) << Cell(m.comp, 3, w)
      << Cell(m.comp_med, 3, w) << Cell(m.nc, 3, w) << Cell(m.nc_med, 3, w)
      << depth_cells(s.view_depth) << "\n"
      << Pad("constant depth", w0) << Pad("-", 6 * w) << depth_cells(s.constant_depth) << "\n";
  } else {
    const DepthMetrics& m = s.depth;
    // One dataset per run: its average over datasets is itself.
    t << "Multi-view depth (Table 2 layout)\n"
      << Pad("", w0) << Pad(TableName(s.dataset) + count, 2 * w) << "AVG\n"
      << Pad("Method", w0) << Pad("rel", w) << Pad("tau", w) << Pad("rel", w) << "tau\n"
      << Pad(s.method, w0) << Cell(m.absrel, 1, w) << Cell(m.inlier_ratio, 1, w)
      << Cell(m.absrel, 1, w) << Cell(m.inlier_ratio, 1, 0) << "\n";
  }
  for (const SceneResult& r : s.scenes) {
    if (!r.ok) t << "failed: " << r.scene << ": " << r.error << "\n";
  }
  return t.str();
}

std::string ResultsCsv(const EvalSummary& s) {
  const bool depth = IsDepthBenchmark(s.dataset);
  std::ostringstream c;
  c << "scene,views,"
    << (depth ? "absrel,inliers103,scale,pixels"
              : TableMetricsCsvHeader() + ",icp_fitness" + ViewDepthCsvHeader())
    << ",status\n";
  c.precision(9);
  for (const SceneResult& r : s.scenes) {
    c << r.scene << "," << r.views;
    if (!r.ok) {
      c << (depth ? ",,,," : ",,,,,,,,,,,,,,,,,");
      std::string e = r.error;
      for (char& ch : e) {
        if (ch == '"') ch = '\'';
      }
      c << ",\"failed: " << e << "\"\n";
      continue;
    }
    if (depth) {
      c << "," << r.depth.absrel << "," << r.depth.inlier_ratio << "," << r.depth.scale << ","
        << r.depth.pixels;
    } else {
      const ReconstructionMetrics& m = r.reconstruction;
      for (double v : m.TableMetrics()) c << "," << v;
      c << "," << m.icp_fitness;
      for (const ViewDepthMetrics* d : {&r.view_depth, &r.constant_depth}) {
        for (double v : d->Values()) c << "," << v;
      }
    }
    c << ",ok\n";
  }
  return c.str();
}

void WriteSummary(const EvalSummary& s, const std::string& out_dir) {
  const fs::path out = fs::path(out_dir) / DatasetName(s.dataset);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) Fail("cannot create ", out.string(), ": ", ec.message());
  WriteFileAtomic((out / "results.csv").string(), ResultsCsv(s));
  WriteFileAtomic((out / "table.txt").string(), FormatTable(s));
  nlohmann::json j = {{"dataset", DatasetName(s.dataset)},
                      {"method", s.method},
                      {"scenes", s.scenes.size()},
                      {"succeeded", s.succeeded}};
  if (IsDepthBenchmark(s.dataset)) {
    j.update({{"absrel", s.depth.absrel}, {"inliers103", s.depth.inlier_ratio}});
  } else {
    j.update(TableMetricsJson(s.reconstruction));
    j.update(ViewDepthJson(s.view_depth, s.constant_depth));
  }
  WriteFileAtomic((out / "summary.json").string(), io::DumpJson(j) + "\n");
}

std::string DescribeSummary(const EvalSummary& summary, const std::string& out_dir) {
  return FormatTable(summary) + "wrote " +
         (fs::path(out_dir) / DatasetName(summary.dataset)).string() +
         "/{results.csv, summary.json, table.txt, timings.csv, run.json, scenes/*.json}\n";
}

}  // namespace test3r::eval
