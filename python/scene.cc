// test3r.reconstruct and test3r.Scene: images to an aligned scene, the way `test3r reconstruct`
// runs it (tools/cmd_reconstruct.cc), and its exports.

#include <pybind11/stl/filesystem.h>
#include <torch/torch.h>

#include <cmath>
#include <filesystem>
#include <optional>

#include "common.h"
#include "test3r/exporter/exporter.h"
#include "test3r/recon/known_cameras.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/util/error.h"

namespace test3r::python {

namespace {

using Path = std::filesystem::path;

struct PyScene {
  recon::ReconstructResult result;
  recon::ReconstructOptions options;
};

// The reconstruct keyword of a library option name (the CLI's flags with '_' for '-').
std::string ReconstructKeyword(const std::string& option) {
  if (option.rfind("align.", 0) == 0) return option.substr(6);
  if (option.rfind("inference.", 0) == 0) return option.substr(10);
  if (option.rfind("ttt.", 0) == 0) {
    const std::string name = option.substr(4);
    for (const char* prefixed : {"lr", "epochs", "accum", "seed", "loss", "memory"})
      if (name == prefixed) return "ttt_" + name;
    return name;
  }
  return option;
}

// A function-try-block: option errors (also those Tune raises inside the pipeline) are reported
// with the reconstruct keyword.
PyScene Reconstruct(Model& m, const py::object& images, std::optional<int> size,
                    const std::string& scene_graph, int niter, const std::string& schedule,
                    double lr, double min_conf_thr, double focal, int batch_size, bool clean_depth,
                    bool mask_sky, const std::optional<Path>& poses, bool ttt, bool shallow,
                    std::optional<double> ttt_lr, std::optional<int> ttt_epochs,
                    std::optional<int> ttt_accum, std::optional<int64_t> prompt_length,
                    std::optional<int> max_triplets, std::optional<uint64_t> ttt_seed,
                    const std::string& ttt_loss, const std::string& prompt_order,
                    const std::string& ttt_memory, const py::object& progress) try {
  PyScene s;
  recon::ReconstructOptions& o = s.options;
  o.size = size.value_or(0);
  o.scene_graph = scene_graph;
  o.align.niter = niter;
  o.align.schedule = schedule;
  o.align.lr = lr;
  o.align.min_conf_thr = min_conf_thr;
  o.focal = focal;
  o.inference.batch_size = batch_size;
  o.clean_depth = clean_depth;
  o.mask_sky = mask_sky;
  if (ttt)
    o.ttt = TuneKwargs(shallow, ttt_lr, ttt_epochs, ttt_accum, prompt_length, max_triplets,
                       ttt_seed, ttt_loss, prompt_order, false, ttt_memory);
  o.Validate();
  // A directory (like --images DIR), or a list of paths / uint8 RGB arrays.
  recon::SceneInput input;
  if (py::isinstance<py::str>(images) || py::hasattr(images, "__fspath__")) {
    input.paths = image::ListImages(Paths({images})[0]);
  } else {
    const auto list = images.cast<std::vector<py::object>>();
    if (list.empty()) Fail("no images");
    if (AllPaths(list)) {
      input.paths = Paths(list);
    } else {
      input.images = PrepareImages(m, list, o.size);
    }
  }
  if (poses) o.known_cameras = recon::ReadCamerasJson(poses->string());

  recon::ReconstructHooks hooks;
  const auto report = [&progress](const char* stage, int done, int total, double loss) {
    Report(progress, stage, done, total, loss);
  };
  hooks.ttt_progress = [&](int done, int total, double loss) { report("ttt", done, total, loss); };
  hooks.inference_progress = [&](int done, int total) { report("inference", done, total, 0.0); };
  hooks.alignment_progress = [&](int iteration, double loss) {
    report("alignment", iteration + 1, o.align.niter, loss);
  };
  // Tuning changes the Model's prompts: alone on the Model, and undone unless the whole call
  // succeeds.
  const ModelAccess access(m, ttt ? ModelAccess::kWrite : ModelAccess::kRead,
                           ttt ? "reconstruct(ttt=True)" : "reconstruct");
  std::optional<RestorePromptsUnlessKept> restore;
  if (ttt) restore.emplace(m.net);  // (a plain reconstruct shares the Model: it writes nothing)
  {
    py::gil_scoped_release nogil;
    s.result = recon::Reconstruct(&m.net, std::move(input), o, hooks);
  }
  if (restore) restore->Keep();
  return s;
} catch (const OptionError& e) {
  throw Error(e.Message(ReconstructKeyword(e.option())));
}

py::list Export(const PyScene& s, const Path& out_dir, bool viewer, bool overwrite, bool mesh,
                double mesh_voxel) {
  const recon::ReconstructResult& r = s.result;
  // What the CLI writes: AlignmentFlags::Exports (tools/alignment_flags.cc) with default flags.
  exporter::ExportOptions e;
  e.min_conf_thr = s.options.align.min_conf_thr;
  e.pair_viewer = r.used_pair_viewer;
  e.viewer = viewer;
  e.overwrite = overwrite;
  e.mesh = mesh;
  if (!(mesh_voxel >= 0) || !std::isfinite(mesh_voxel))
    throw Error("mesh_voxel " + std::to_string(mesh_voxel) + " must be >= 0 (0: automatic)");
  e.mesh_voxel = mesh_voxel;
  e.run_info = recon::DescribeRun(r, s.options);
  exporter::ExportSummary summary;
  {
    py::gil_scoped_release nogil;
    summary = exporter::ExportScene(r.scene, r.images, out_dir.string(), e);
  }
  return py::cast(summary.files);
}

at::Tensor Intrinsics(const align::Scene& scene) {
  const at::Tensor f = scene.focals.detach().cpu();
  const at::Tensor pp = scene.principal_points.detach().cpu();
  at::Tensor k = torch::zeros({f.size(0), 3, 3}, f.options());
  k.select(1, 0).select(1, 0).copy_(f);
  k.select(1, 1).select(1, 1).copy_(f);
  k.select(1, 0).select(1, 2).copy_(pp.select(1, 0));
  k.select(1, 1).select(1, 2).copy_(pp.select(1, 1));
  k.select(1, 2).select(1, 2).fill_(1);
  return k;
}

}  // namespace

void RegisterScene(py::module_& m) {
  py::class_<PyScene>(m, "Scene",
                      "An aligned scene (test3r.reconstruct): per image lists of numpy maps at the "
                      "network resolution, the cameras, and export().")
      .def_property_readonly(
          "pts3d", [](const PyScene& s) { return ToNumpyList(s.result.scene.pts3d); },
          "world points per image, float32 [H, W, 3]")
      .def_property_readonly(
          "depth", [](const PyScene& s) { return ToNumpyList(s.result.scene.depthmaps); },
          "depth maps per image, float32 [H, W]")
      .def_property_readonly(
          "conf", [](const PyScene& s) { return ToNumpyList(s.result.scene.conf); },
          "confidence per image, float32 [H, W]")
      .def_property_readonly(
          "masks", [](const PyScene& s) { return ToNumpyList(s.result.scene.masks); },
          "bool [H, W] per image: conf > min_conf_thr")
      .def_property_readonly(
          "rgb",
          [](const PyScene& s) {
            py::list out;
            for (const auto& im : s.result.images) out.append(ToNumpy(im.rgb));
            return out;
          },
          "the network's input pixels per image, uint8 [H, W, 3]")
      .def_property_readonly(
          "image_paths",
          [](const PyScene& s) {
            std::vector<std::string> paths;
            for (const auto& im : s.result.images) paths.push_back(im.path);
            return paths;
          },
          "the file of each view ('' for arrays; a lone image appears twice)")
      .def_property_readonly(
          "cams_to_world", [](const PyScene& s) { return ToNumpy(s.result.scene.poses_c2w); },
          "camera-to-world poses [n, 4, 4] (OpenCV camera axes)")
      .def_property_readonly(
          "focals", [](const PyScene& s) { return ToNumpy(s.result.scene.focals); },
          "focal lengths [n] in network pixels")
      .def_property_readonly(
          "principal_points",
          [](const PyScene& s) { return ToNumpy(s.result.scene.principal_points); },
          "principal points [n, 2] in network pixels")
      .def_property_readonly(
          "intrinsics", [](const PyScene& s) { return ToNumpy(Intrinsics(s.result.scene)); },
          "K [n, 3, 3] at the network resolution")
      .def_property_readonly(
          "loss_curve", [](const PyScene& s) { return s.result.scene.loss_curve; },
          "the alignment loss before each iteration (empty for the pair viewer)")
      .def_property_readonly(
          "final_loss", [](const PyScene& s) { return s.result.scene.final_loss; },
          "the alignment's last loss; 0.0 for the pair viewer (two images, nothing optimised)")
      .def_property_readonly("used_pair_viewer",
                             [](const PyScene& s) { return s.result.used_pair_viewer; })
      .def_property_readonly(
          "seconds",
          [](const PyScene& s) {
            const auto& t = s.result.seconds;
            py::dict d;
            d["load"] = t.load;
            d["ttt"] = t.ttt;
            d["inference"] = t.inference;
            d["alignment"] = t.alignment;
            return d;
          },
          "seconds per stage")
      .def_property_readonly(
          "ttt_consistency",
          [](const PyScene& s) -> std::optional<std::pair<double, double>> {
            if (!s.result.tuning) return std::nullopt;
            return std::pair{s.result.tuning->consistency_before,
                             s.result.tuning->consistency_after};
          },
          "with ttt=True: mean |X1 - X2| over the triplets (before, after); else None")
      .def("export", &Export, py::arg("out_dir"), py::arg("viewer") = true,
           py::arg("overwrite") = false, py::arg("mesh") = false, py::arg("mesh_voxel") = 0.0,
           "Writes the files of `test3r reconstruct --out` (scene.npz/ply/glb, cameras.json,\n"
           "sparse/0, depth/, conf/, preview/, viewer.html; with mesh=True also mesh.ply and\n"
           "mesh.glb, the TSDF of the confident depth maps at voxel mesh_voxel, 0: automatic);\n"
           "returns their relative paths.\n"
           "A folder holding an earlier run's outputs is refused unless overwrite=True, which\n"
           "replaces them (removing the files that run recorded and this one does not write).");

  const recon::ReconstructOptions d;
  m.def(
      "reconstruct", &Reconstruct, py::arg("model"), py::arg("images"),
      py::arg("size") = py::none(), py::arg("scene_graph") = d.scene_graph,
      py::arg("niter") = d.align.niter, py::arg("schedule") = d.align.schedule,
      py::arg("lr") = d.align.lr, py::arg("min_conf_thr") = d.align.min_conf_thr,
      py::arg("focal") = d.focal, py::arg("batch_size") = d.inference.batch_size,
      py::arg("clean_depth") = d.clean_depth, py::arg("mask_sky") = d.mask_sky,
      py::arg("poses") = py::none(), py::arg("ttt") = false, py::arg("shallow") = false,
      py::arg("ttt_lr") = py::none(), py::arg("ttt_epochs") = py::none(),
      py::arg("ttt_accum") = py::none(), py::arg("prompt_length") = py::none(),
      py::arg("max_triplets") = py::none(), py::arg("ttt_seed") = py::none(),
      py::arg("ttt_loss") = "l1", py::arg("prompt_order") = "paper", py::arg("ttt_memory") = "low",
      py::arg("progress") = py::none(),
      "Images (a directory, or a list of paths / HxWx3 uint8 RGB arrays) to an aligned Scene, as\n"
      "`test3r reconstruct`: optional Test3R tuning (ttt=True; the model keeps the prompts),\n"
      "pairs of the scene graph, the network, then the pair viewer (two images) or the global\n"
      "aligner. The keywords are the CLI's flags with '_' for '-'; poses: a cameras.json.\n"
      "progress: None, True (a counter on stderr) or a callable(stage, done, total, loss).\n"
      "With ttt=True the call has the model alone (other threads' calls on it wait) and, on any\n"
      "exception, leaves the model's prompts as they were before the call.");
}

}  // namespace test3r::python
