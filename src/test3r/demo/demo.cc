#include "test3r/demo/demo.h"

#include <torch/torch.h>

#include <algorithm>
#include <filesystem>
#include <iomanip>
#include <ostream>
#include <sstream>

#include "test3r/align/geometry.h"
#include "test3r/eval/datasets.h"
#include "test3r/eval/runner.h"
#include "test3r/exporter/exporter.h"
#include "test3r/util/error.h"
#include "test3r/viewer/scene_adapter.h"
#include "test3r/viewer/viewer.h"

namespace fs = std::filesystem;

namespace test3r::demo {

ttt::TuneOptions DemoOptions::DefaultTuning() {
  ttt::TuneOptions o;
  o.lr = 1e-5;  // the paper's; also the lowest validation depth AbsRel, deep and shallow
  o.epochs = 1;
  o.accum = 2;
  o.prompt_length = 32;
  o.triplets.distinct_sources = true;
  return o;
}

namespace {

// The ground truth's world points of every valid pixel, coloured by the images.
viewer::PointCloud TruthCloud(const eval::EvalScene& truth, std::vector<at::Tensor>* per_view) {
  viewer::PointCloud cloud;
  for (size_t i = 0; i < truth.images.size(); ++i) {
    std::vector<float> xyz;
    std::vector<uint8_t> valid;
    eval::DepthToWorld(truth.depths[i], truth.intrinsics[i], truth.poses[i], &xyz, &valid);
    const at::Tensor rgb = truth.images[i].rgb.reshape({-1, 3}).contiguous();
    const uint8_t* colour = rgb.data_ptr<uint8_t>();
    at::Tensor view = torch::full({static_cast<int64_t>(valid.size()), 3}, NAN);
    for (size_t p = 0; p < valid.size(); ++p) {
      if (!valid[p]) continue;
      for (int c = 0; c < 3; ++c) {
        cloud.xyz.push_back(xyz[3 * p + c]);
        cloud.rgb.push_back(colour[3 * p + c]);
        view[p][c] = xyz[3 * p + c];
      }
    }
    per_view->push_back(view);
  }
  return cloud;
}

// The run's page data moved into the ground truth's frame by the similarity that best maps its
// confident points onto the ground-truth points of the same pixels, so that the comparison page
// can show every run with one camera.
viewer::ViewerScene InTruthFrame(const recon::ReconstructResult& r,
                                 const std::vector<at::Tensor>& truth_points) {
  std::vector<at::Tensor> x, y, w;
  for (size_t i = 0; i < truth_points.size(); ++i) {
    const at::Tensor pred = r.scene.pts3d[i].detach().cpu().to(torch::kFloat32).reshape({-1, 3});
    const at::Tensor gt = truth_points[i];
    const at::Tensor ok = torch::isfinite(gt).all(1) & torch::isfinite(pred).all(1) &
                          r.scene.masks[i].cpu().reshape({-1});
    x.push_back(pred.index({ok}));
    y.push_back(gt.index({ok}));
    w.push_back(r.scene.conf[i].detach().cpu().to(torch::kFloat32).reshape({-1}).index({ok}));
  }
  viewer::ViewerScene page = viewer::MakeViewerScene(r.scene, r.images);
  const at::Tensor xs = torch::cat(x);
  if (xs.size(0) < 3) return page;  // nothing to register: keep the run's own frame
  const align::Similarity sim = align::RigidPointsRegistration(xs, torch::cat(y), torch::cat(w));
  const at::Tensor mt = sim.Matrix().to(torch::kFloat64).contiguous();
  const double* m = mt.data_ptr<double>();  // [[s R, t], [0, 1]] row-major
  const auto map = [&](const double p[3], double out[3]) {
    for (int r = 0; r < 3; ++r)
      out[r] = m[4 * r] * p[0] + m[4 * r + 1] * p[1] + m[4 * r + 2] * p[2] + m[4 * r + 3];
  };
  for (size_t k = 0; k < page.xyz.size(); k += 3) {
    const double p[3] = {page.xyz[k], page.xyz[k + 1], page.xyz[k + 2]};
    double q[3];
    map(p, q);
    for (int c = 0; c < 3; ++c) page.xyz[k + c] = static_cast<float>(q[c]);
  }
  const at::Tensor rt = sim.rotation.to(torch::kFloat64).cpu().contiguous();
  const double* rot = rt.data_ptr<double>();
  for (viewer::ViewerCamera& cam : page.cameras) {
    const double centre[3] = {cam.cam_to_world[3], cam.cam_to_world[7], cam.cam_to_world[11]};
    double moved[3];
    map(centre, moved);
    for (int r = 0; r < 3; ++r) {
      double row[3] = {0, 0, 0};
      for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 3; ++k) row[c] += rot[3 * r + k] * cam.cam_to_world[4 * k + c];
      for (int c = 0; c < 3; ++c) cam.cam_to_world[4 * r + c] = row[c];
      cam.cam_to_world[4 * r + 3] = moved[r];
    }
  }
  return page;
}

}  // namespace

DemoResult RunDemo(model::Dust3r& net, const DemoOptions& options, const DemoHooks& hooks) {
  CheckRangesOf(options, DemoOptionTable);
  const model::InputSize input = net->config().Input();
  DemoResult result;
  result.name = options.name;
  // 1. The held-out scene, in the synthetic dataset layout, at the model's input size.
  synth::SynthOptions& scene = result.scene;
  scene.scenes = 1;
  scene.views = options.views;
  scene.seed = options.scene_seed;
  scene.style = synth::ParseStyle(options.style);
  scene.width = input.size;
  scene.height = input.size * 3 / 4;
  scene.focal_min = options.focal_min;
  scene.focal_max = options.focal_max;
  result.scene_dir = (fs::path(options.out_dir) / "scene").string();
  fs::create_directories(result.scene_dir);
  synth::WriteDataset(scene, result.scene_dir);
  eval::DatasetOptions data;
  data.root = result.scene_dir;
  data.size = input.size;
  data.patch_size = input.patch_size;
  const eval::EvalScene truth = eval::Dataset::Open(eval::DatasetKind::kSynthetic, data)->Load(0);
  if (hooks.scene_ready) hooks.scene_ready(result);

  // 2. Three reconstructions: the network as it is, then with deep (Test3R) and shallow
  // (Test3R-S) prompts tuned on this scene, each from fresh zero prompts.
  recon::ReconstructOptions recon;
  recon.align.schedule = "linear";  // Test3R's evaluation setting
  eval::EvalOptions scoring;
  scoring.dataset = eval::DatasetKind::kSynthetic;
  std::vector<at::Tensor> truth_points;
  const viewer::PointCloud truth_cloud = TruthCloud(truth, &truth_points);
  std::vector<viewer::ViewerScene> pages;
  std::vector<std::string> page_names;
  struct Variant {
    const char* dir;
    const char* label;
    std::optional<model::PromptVariant> prompts;
  };
  for (const Variant& v :
       {Variant{"dust3r", "DUSt3R", std::nullopt},
        Variant{"test3r", "DUSt3R + Test3R", model::PromptVariant::kDeep},
        Variant{"test3r_s", "DUSt3R + Test3R-S", model::PromptVariant::kShallow}}) {
    DemoRun run;
    run.label = v.label;
    run.dir = (fs::path(options.out_dir) / v.dir).string();
    if (v.prompts) {
      run.tune = options.tune;
      run.tune->variant = *v.prompts;
    }
    if (hooks.run_started) hooks.run_started(run);
    recon.ttt = run.tune;
    net->clear_prompts();
    const recon::ReconstructResult r =
        recon::Reconstruct(&net, {{}, truth.images, {}}, recon, hooks.reconstruct);
    net->clear_prompts();
    run.seconds = r.seconds.ttt + r.seconds.inference + r.seconds.alignment;
    const eval::SceneResult score =
        eval::ScoreScene(eval::DatasetKind::kSynthetic, truth, r.scene, scoring);
    run.ok = score.ok;
    run.error = score.error;
    run.metrics = score.reconstruction;
    run.depth = score.view_depth;
    if (run.ok) result.constant_depth = score.constant_depth;  // the same for every run
    if (run.ok) {
      exporter::ExportOptions exports;
      exports.colmap = false;
      exports.overwrite = true;  // the demo's folder is its own: a rerun replaces it
      exports.viewer = options.viewer;
      exports.viewer_points = options.viewer_points;
      exports.min_conf_thr = recon.align.min_conf_thr;
      exports.run_info = recon::DescribeRun(r, recon);
      exporter::ExportScene(r.scene, r.images, run.dir, exports);
      if (options.viewer) {
        pages.push_back(InTruthFrame(r, truth_points));
        page_names.push_back(run.label);
      }
    }
    result.runs.push_back(run);
    if (hooks.run_finished) hooks.run_finished(result.runs.back(), r);
  }
  if (options.viewer && !pages.empty()) {
    viewer::ComparisonPage page;
    for (size_t k = 0; k < pages.size(); ++k) page.scenes.push_back({page_names[k], &pages[k]});
    page.metrics.columns = {"method", "Acc",    "Acc-med", "Comp",  "Comp-med",
                            "NC",     "NC-med", "AbsRel",  "d<1.25"};
    for (const DemoRun& run : result.runs) {
      if (!run.ok) continue;
      const eval::ReconstructionMetrics& m = run.metrics;
      page.metrics.rows.push_back({run.label, m.acc, m.acc_med, m.comp, m.comp_med, m.nc, m.nc_med,
                                   run.depth.abs_rel, run.depth.delta_1_25});
    }
    const eval::ViewDepthMetrics& c = result.constant_depth;
    page.metrics.rows.push_back(
        {"constant depth", "-", "-", "-", "-", "-", "-", c.abs_rel, c.delta_1_25});
    page.ground_truth = truth_cloud;
    viewer::ViewerOptions view;
    view.max_points = options.viewer_points;
    view.conf_threshold = recon.align.min_conf_thr;
    view.title = "test3r demo, " + options.name + " scene: DUSt3R, + Test3R, + Test3R-S";
    result.page = (fs::path(options.out_dir) / "index.html").string();
    viewer::WriteComparisonHtml(result.page, page, view);
  }
  return result;
}

std::string FormatDemoTable(const DemoResult& result) {
  std::ostringstream t;
  t << std::left << std::setw(18) << "method" << std::right;
  for (const char* c : {"Acc", "Acc-med", "Comp", "Comp-med", "NC", "NC-med", "AbsRel", "d<1.25"})
    t << std::setw(9) << c;
  t << "\n" << std::fixed << std::setprecision(4);
  for (const DemoRun& run : result.runs) {
    if (!run.ok) {
      t << run.label << "  (failed)\n";
      continue;
    }
    const eval::ReconstructionMetrics& m = run.metrics;
    t << std::left << std::setw(18) << run.label << std::right;
    for (double v : {m.acc, m.acc_med, m.comp, m.comp_med, m.nc, m.nc_med, run.depth.abs_rel,
                     run.depth.delta_1_25})
      t << std::setw(9) << v;
    t << "\n";
  }
  // A constant depth has no point cloud to score: only its depth columns.
  t << std::left << std::setw(18) << "constant depth" << std::right;
  for (int k = 0; k < 6; ++k) t << std::setw(9) << "-";
  for (double v : {result.constant_depth.abs_rel, result.constant_depth.delta_1_25})
    t << std::setw(9) << v;
  t << "\n";
  return t.str();
}

std::vector<DemoOptions> DemoScenes(const std::string& which, const DemoOptions& base) {
  struct Preset {
    const char* name;
    uint64_t seed;
    const char* style;
    double focal_min, focal_max;
  };
  static constexpr Preset kPresets[] = {{"in-domain", 4243, "mixed", 0.7, 1.1},
                                        {"shifted", 4242, "pastel", 1.2, 1.6}};
  if (which != "both" && which != "in-domain" && which != "shifted")
    Fail("demo: --scenes ", which, ": expected both, in-domain or shifted");
  std::vector<DemoOptions> scenes;
  for (const Preset& preset : kPresets) {
    if (which != "both" && which != preset.name) continue;
    DemoOptions scene = base;
    scene.name = preset.name;
    scene.scene_seed = preset.seed;
    scene.style = preset.style;
    scene.focal_min = preset.focal_min;
    scene.focal_max = preset.focal_max;
    scenes.push_back(scene);
  }
  for (DemoOptions& scene : scenes) {
    std::string folder = scene.name;
    std::replace(folder.begin(), folder.end(), '-', '_');
    scene.out_dir = (fs::path(base.out_dir) / folder).string();
  }
  return scenes;
}

std::string WriteDemoIndex(const std::string& out_dir, const std::vector<DemoOptions>& scenes,
                           const std::vector<DemoResult>& results) {
  std::vector<viewer::PageLink> links;
  for (size_t k = 0; k < scenes.size() && k < results.size(); ++k) {
    if (results[k].page.empty()) continue;
    const DemoOptions& o = scenes[k];
    std::ostringstream caption;
    caption << o.views << " views, style " << o.style << ", focal " << o.focal_min << "-"
            << o.focal_max << " image widths, data seed " << o.scene_seed << "\n\n"
            << FormatDemoTable(results[k]);
    links.push_back({o.name + " scene", fs::relative(results[k].page, out_dir).generic_string(),
                     caption.str()});
  }
  if (links.empty()) return "";
  const std::string page = (fs::path(out_dir) / "index.html").string();
  viewer::WriteLinksHtml(page, "test3r demo: the bundled model without and with Test3R", links);
  return page;
}

OptionTable DemoOptionTable(DemoOptions* o) {
  return {{"out", &o->out_dir, "output directory"},
          OptionSpec{"views", &o->views, "views of the scene"}.Range(2, 64),
          OptionSpec{"viewer-points", &o->viewer_points, "at most this many points per page scene"}
              .Range(1, exporter::kMaxViewerPoints)};
}

DemoHooks TextHooks(const DemoOptions& o, std::ostream& out, std::ostream& err) {
  DemoHooks hooks;
  hooks.scene_ready = [o, &out](const DemoResult& r) {
    out << o.name << " scene: " << o.views << " views " << r.scene.width << "x" << r.scene.height
        << ", style " << o.style << ", focal " << o.focal_min << "-" << o.focal_max
        << " image widths, seed " << o.scene_seed << " -> " << r.scene_dir << "\n";
  };
  hooks.run_started = [&out](const DemoRun& run) {
    if (!run.tune) return;
    out << run.label << ": " << model::ToString(run.tune->variant) << " prompts, Np "
        << run.tune->prompt_length << ", lr " << run.tune->lr << ", " << run.tune->epochs
        << " epoch(s)\n";
  };
  hooks.run_finished = [&out, &err](const DemoRun& run, const recon::ReconstructResult& r) {
    if (r.tuning) out << ttt::DescribeTuning(*r.tuning, *run.tune);
    if (!run.ok) {
      err << run.label << ": the reconstruction cannot be scored: " << run.error << "\n";
      return;
    }
    out << run.label << ": " << std::setprecision(3) << run.seconds << " s -> " << run.dir
        << "/{scene.ply,scene.glb,cameras.json,...}\n";
  };
  return hooks;
}

std::string DescribeDemo(const DemoResult& r) {
  std::string text = "\n" + r.name + " scene\n" + FormatDemoTable(r) +
                     "(Acc / Comp: mean and median distances after the protocol's normalisation, "
                     "lower is better; NC: normal consistency, higher is better)\n";
  if (!r.page.empty())
    text += "open " + r.page + " in a browser to see the three reconstructions of this scene\n";
  return text;
}

}  // namespace test3r::demo
