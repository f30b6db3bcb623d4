// test3r.Model (load once, infer a pair, tune Test3R prompts) and test3r.Prompts.

#include <pybind11/functional.h>
#include <pybind11/stl/filesystem.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <optional>
#include <sstream>

#include "common.h"
#include "test3r/io/json.h"
#include "test3r/io/safetensors.h"
#include "test3r/model/prompts.h"
#include "test3r/model/weights.h"
#include "test3r/recon/inference.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/ttt/tuner.h"
#include "test3r/util/error.h"

#ifndef TEST3R_DEFAULT_MODEL_DIR
#define TEST3R_DEFAULT_MODEL_DIR "models/test3r_small"
#endif

namespace test3r::python {

namespace {

using Path = std::filesystem::path;

// The Model locks this thread holds, with the call that took each.
struct HeldLock {
  const ModelLock* lock;
  ModelAccess::Mode mode;
  const char* call;
};
thread_local std::vector<HeldLock> held_locks;

}  // namespace

ModelAccess::ModelAccess(const Model& m, Mode mode, const char* call)
    : lock_(m.lock.get()), mode_(mode) {
  const auto mine = std::find_if(held_locks.begin(), held_locks.end(),
                                 [&](const HeldLock& h) { return h.lock == lock_; });
  if (mine != held_locks.end()) {
    if (mode == kRead && mine->mode == kRead) {
      nested_ = true;
      return;
    }
    Fail("Model.", call, " cannot run inside Model.", mine->call,
         " on the same Model (it was called from that call's progress callback)");
  }
  const auto try_lock = [&](std::chrono::milliseconds wait) {
    return mode == kWrite ? lock_->mutex.try_lock_for(wait)
                          : lock_->mutex.try_lock_shared_for(wait);
  };
  if (!try_lock(std::chrono::milliseconds(0))) {
    // Another thread tunes (or infers while this call tunes): wait for it without the GIL, which
    // its progress callbacks need, and let Ctrl-C end the wait.
    for (;;) {
      bool locked;
      {
        py::gil_scoped_release nogil;
        locked = try_lock(std::chrono::milliseconds(50));
      }
      if (locked) break;
      if (PyErr_CheckSignals() != 0) throw py::error_already_set();
    }
  }
  held_locks.push_back({lock_, mode, call});
}

ModelAccess::~ModelAccess() {
  if (nested_) return;
  const auto mine = std::find_if(held_locks.begin(), held_locks.end(),
                                 [&](const HeldLock& h) { return h.lock == lock_; });
  if (mine != held_locks.end()) held_locks.erase(mine);
  if (mode_ == kWrite) {
    lock_->mutex.unlock();
  } else {
    lock_->mutex.unlock_shared();
  }
}

namespace {

// Tuned (or loaded) prompts, with what the tuning reported.
struct PyPrompts {
  model::Prompts prompts;
  std::vector<double> losses;
  double consistency_before = -1, consistency_after = -1;
  int num_triplets = 0;
};

// The bundled model: the copy pip installed beside the package (share/test3r/ of its
// environment), else the source tree's.
std::string DefaultModelDir() {
#ifdef TEST3R_INSTALLED_MODEL_DIR
  const Path module = py::module_::import("test3r").attr("__file__").cast<std::string>();
  const Path installed = (module.parent_path() / TEST3R_INSTALLED_MODEL_DIR).lexically_normal();
  std::error_code ec;
  if (std::filesystem::exists(installed / "model.safetensors", ec)) return installed.string();
#endif
  return TEST3R_DEFAULT_MODEL_DIR;
}

// The library's MakeModel (as the CLI's): threads, device and dtype checked, then loaded or built
// (the bundled model when neither is given), then placed.
Model MakeModel(const std::optional<Path>& weights, const std::optional<Path>& random_init,
                uint64_t seed, const std::string& device, const std::string& dtype,
                std::optional<int> threads) {
  if (weights && random_init) Fail("give weights or random_init, not both");
  Model m;
  m.runtime.device = device;
  m.runtime.dtype = dtype;
  m.runtime.threads = threads.value_or(0);
  model::ModelSource source;
  if (random_init)
    source.random_init = random_init->string(), source.seed = seed;
  else
    source.weights = weights ? weights->string() : DefaultModelDir();
  py::gil_scoped_release nogil;
  m.net = model::MakeModel(source, m.runtime);
  return m;
}

py::dict Config(const Model& m) {
  const std::string text = io::DumpJsonWithInfinity(m.net->config().ToJson());
  return py::module_::import("json").attr("loads")(text);
}

int64_t NumParameters(const Model& m) {
  int64_t n = 0;
  for (const auto& p : m.net->parameters()) n += p.numel();
  return n;
}

py::dict Infer(Model& m, const py::object& image1, const py::object& image2,
               std::optional<int> size) {
  const ModelAccess access(m, ModelAccess::kRead, "infer");
  const std::vector<image::Image> im = PrepareImages(m, {image1, image2}, size.value_or(0));
  model::PairOutput out;
  {
    py::gil_scoped_release nogil;
    out = recon::InferPair(m.net, im[0].tensor, im[1].tensor);
  }
  py::dict d;
  d["pts3d_1"] = ToNumpy(out.view1.pts3d[0].to(torch::kFloat32));
  d["conf_1"] = ToNumpy(out.view1.conf[0].to(torch::kFloat32));
  d["pts3d_2"] = ToNumpy(out.view2.pts3d[0].to(torch::kFloat32));
  d["conf_2"] = ToNumpy(out.view2.conf[0].to(torch::kFloat32));
  return d;
}

template <typename T>
void Set(T* field, const std::optional<T>& value) {
  if (value) *field = *value;
}

}  // namespace

ttt::TuneOptions TuneKwargs(bool shallow, std::optional<double> lr, std::optional<int> epochs,
                            std::optional<int> accum, std::optional<int64_t> prompt_length,
                            std::optional<int> max_triplets, std::optional<uint64_t> seed,
                            const std::string& loss, const std::string& order,
                            bool distinct_sources, const std::string& memory) {
  ttt::TuneRequest r;
  Set(&r.options.lr, lr);
  Set(&r.options.epochs, epochs);
  Set(&r.options.accum, accum);
  Set(&r.options.prompt_length, prompt_length);
  Set(&r.options.triplets.max_triplets, max_triplets);
  Set(&r.options.triplets.seed, seed);
  r.options.triplets.distinct_sources = distinct_sources;
  r.shallow = shallow;
  r.loss = loss;
  r.order = order;
  r.memory = memory;
  return r.Resolve();
}

namespace {

PyPrompts Tune(Model& m, const std::vector<py::object>& images, bool shallow,
               std::optional<double> lr, std::optional<int> epochs, std::optional<int> accum,
               std::optional<int64_t> prompt_length, std::optional<int> max_triplets,
               std::optional<uint64_t> seed, const std::string& loss, const std::string& order,
               bool distinct_sources, const std::string& memory, std::optional<int> size,
               const py::object& progress) {
  if (images.empty()) Fail("tune needs at least one image");
  const ttt::TuneOptions o = TuneKwargs(shallow, lr, epochs, accum, prompt_length, max_triplets,
                                        seed, loss, order, distinct_sources, memory);
  const ModelAccess access(m, ModelAccess::kWrite, "tune");
  const c10::Device device = model::ModelDevice(m.net);
  std::vector<at::Tensor> tensors;
  for (const auto& im : PrepareImages(m, images, size.value_or(0)))
    tensors.push_back(im.tensor.to(device));
  const auto report = [&progress](int done, int total, double value) {
    Report(progress, "ttt", done, total, value);
  };
  RestorePromptsUnlessKept restore(m.net);
  ttt::TuneResult r;
  {
    py::gil_scoped_release nogil;
    r = ttt::Tune(m.net, tensors, o, report);
  }
  restore.Keep();
  return {r.prompts, r.losses, r.consistency_before, r.consistency_after, r.num_triplets};
}

PyPrompts LoadPrompts(const Path& path, const Model* m) {
  PyPrompts p;
  if (m != nullptr) {
    const auto& c = m->net->config();
    p.prompts = model::LoadPrompts(path.string(), c.enc_depth, c.enc_embed_dim);
    return p;
  }
  // Without a model the file's own shape is the reference; set_prompts checks it.
  const io::TensorFile file = io::LoadSafetensors(path.string());
  const at::Tensor& t = file.at("prompts");
  if (t.dim() != 3) Fail(path.string(), ": prompts of shape ", t.sizes(), " are not [L, Np, D]");
  p.prompts = model::LoadPrompts(path.string(), t.size(0), t.size(2));
  return p;
}

void SetPrompts(Model& m, const PyPrompts& p) {
  const auto& c = m.net->config();
  const at::Tensor& t = p.prompts.tokens;
  const int64_t layers = p.prompts.variant == model::PromptVariant::kDeep ? c.enc_depth : 1;
  if (!t.defined() || t.dim() != 3 || t.size(0) != layers || t.size(2) != c.enc_embed_dim)
    Fail("prompts of shape ", t.defined() ? t.sizes() : at::IntArrayRef{},
         " do not fit this encoder (", model::ToString(p.prompts.variant), " prompts need [",
         layers, ", Np, ", c.enc_embed_dim, "])");
  model::Prompts placed = p.prompts;
  placed.tokens = t.to(model::ModelDevice(m.net));
  const ModelAccess access(m, ModelAccess::kWrite, "set_prompts");
  m.net->set_prompts(placed);
}

}  // namespace

void RegisterModel(py::module_& m) {
  py::class_<PyPrompts>(m, "Prompts",
                        "Test3R visual prompts: tokens [L, Np, D] (L = encoder depth, or 1 for "
                        "shallow), tuned by Model.tune or loaded from a file.")
      .def_property_readonly(
          "tokens", [](const PyPrompts& p) { return ToNumpy(p.prompts.tokens); },
          "float32 array [L, Np, D]")
      .def_property_readonly(
          "variant", [](const PyPrompts& p) { return model::ToString(p.prompts.variant); },
          "'deep' (Test3R) or 'shallow' (Test3R-S)")
      .def_property_readonly(
          "order", [](const PyPrompts& p) { return model::ToString(p.prompts.order); },
          "'paper' or 'official'")
      .def_property_readonly(
          "length", [](const PyPrompts& p) { return p.prompts.length(); }, "Np")
      .def_readonly("losses", &PyPrompts::losses, "every triplet's training loss (tune only)")
      .def_readonly("consistency_before", &PyPrompts::consistency_before,
                    "mean |X1 - X2| over the triplets before tuning (-1 when not tuned)")
      .def_readonly("consistency_after", &PyPrompts::consistency_after,
                    "mean |X1 - X2| over the triplets after tuning (-1 when not tuned)")
      .def_readonly("num_triplets", &PyPrompts::num_triplets)
      .def(
          "save",
          [](const PyPrompts& p, const Path& path) {
            py::gil_scoped_release nogil;
            model::SavePrompts(path.string(), p.prompts);
          },
          py::arg("path"), "Writes the prompts as the CLI does (tune --out): a .safetensors file.")
      .def_static(
          "load", [](const Path& path, const Model* model) { return LoadPrompts(path, model); },
          py::arg("path"), py::arg("model") = py::none(),
          "Reads prompts written by save / `test3r tune`; with a model, checks that they fit it.")
      .def("__repr__", [](const PyPrompts& p) {
        const at::Tensor& t = p.prompts.tokens;
        return "<test3r.Prompts " + std::string(model::ToString(p.prompts.variant)) + " " +
               std::to_string(t.size(0)) + " x " + std::to_string(p.prompts.length()) + " x " +
               std::to_string(t.size(2)) + ">";
      });

  const ttt::TuneOptions tune_defaults;
  std::ostringstream doc;
  doc << "Test3R test-time training on the images (paths or uint8 arrays), as `test3r tune`.\n"
      << "None keeps the library default (lr " << tune_defaults.lr << ", epochs "
      << tune_defaults.epochs << ", accum " << tune_defaults.accum << ", prompt_length "
      << tune_defaults.prompt_length << ", max_triplets " << tune_defaults.triplets.max_triplets
      << ", seed " << tune_defaults.triplets.seed
      << "). loss 'l1' or 'scale-invariant'; memory 'low' (activations recomputed in backward) or\n"
      << "'fast' (kept).\nprogress: None, True (a counter on stderr) or a "
         "callable(stage, done, total, loss). The model keeps the tuned prompts; returns them.\n"
      << "On any exception (Ctrl-C, an error raised by progress, ...) the model keeps exactly\n"
      << "the prompts it had before the call. Other threads' calls on this Model wait\n"
      << "until the tuning ends.";
  static const std::string tune_doc = doc.str();  // pybind11 keeps the pointer
  py::class_<Model>(
      m, "Model",
      "A DUSt3R network, loaded once. weights: a model directory (model.safetensors "
      "+ config.json), a .safetensors file or an official .pth (default: the bundled "
      "models/test3r_small); random_init: a config.json built with random weights "
      "(seed). device 'cpu' or 'cuda', dtype 'auto' (bf16 on CPUs with native bf16 "
      "and on CUDA, fp32 elsewhere), 'fp32', 'bf16' or 'fp16' (CUDA), threads: "
      "for LibTorch, OpenMP and OpenBLAS, process-wide (None or 0 = the environment's, as "
      "PyTorch: OMP_NUM_THREADS, else one per core).\n\n"
      "Threads: tuning (tune, reconstruct(ttt=True)) and set_prompts / "
      "clear_prompts have the Model alone; infer, reconstruct and prompts may run "
      "together. A call that meets the other kind in another thread waits for it "
      "(the GIL released, Ctrl-C still stops the wait), so an inference never sees "
      "prompts being tuned. A call on this Model from inside one of its own "
      "progress callbacks raises test3r.Error (except a read inside a read).")
      .def(py::init(&MakeModel), py::arg("weights") = py::none(),
           py::arg("random_init") = py::none(), py::arg("seed") = 0, py::arg("device") = "cpu",
           py::arg("dtype") = "auto", py::arg("threads") = py::none())
      .def_property_readonly("config", &Config, "the architecture (config.json keys), a dict")
      .def_property_readonly("num_parameters", &NumParameters)
      .def_property_readonly(
          "device", [](const Model& m) { return m.runtime.device; }, "'cpu' or 'cuda'")
      .def_property_readonly(
          "threads", [](const Model&) { return model::CurrentThreads(); },
          "LibTorch's intra-op thread count now (process-wide: the last Model built set it)")
      .def_property_readonly(
          "dtype", [](const Model& m) { return model::DtypeName(m.runtime); },
          "the transformer's dtype in use: 'fp32', 'bf16' or 'fp16' (what 'auto' chose)")
      .def("infer", &Infer, py::arg("image1"), py::arg("image2"), py::arg("size") = py::none(),
           "The network on one pair, as `test3r infer`: a dict of float32 arrays pts3d_1 [H,W,3],\n"
           "conf_1 [H,W], pts3d_2 [H,W,3] (view 2 in camera 1's frame), conf_2 [H,W]. Images are\n"
           "file paths or HxWx3 uint8 RGB arrays; size: the network input (None = the model's).")
      .def("tune", &Tune, py::arg("images"), py::arg("shallow") = false, py::arg("lr") = py::none(),
           py::arg("epochs") = py::none(), py::arg("accum") = py::none(),
           py::arg("prompt_length") = py::none(), py::arg("max_triplets") = py::none(),
           py::arg("seed") = py::none(), py::arg("loss") = "l1", py::arg("order") = "paper",
           py::arg("distinct_sources") = false, py::arg("memory") = "low",
           py::arg("size") = py::none(), py::arg("progress") = py::none(), tune_doc.c_str())
      .def("set_prompts", &SetPrompts, py::arg("prompts"),
           "Use these prompts for every later call (checked against the encoder).")
      .def(
          "clear_prompts",
          [](Model& m) {
            const ModelAccess access(m, ModelAccess::kWrite, "clear_prompts");
            m.net->clear_prompts();
          },
          "Back to the plain network.")
      .def_property_readonly(
          "prompts",
          [](const Model& m) -> std::optional<PyPrompts> {
            const ModelAccess access(m, ModelAccess::kRead, "prompts");
            if (!m.net->prompts().active()) return std::nullopt;
            return PyPrompts{m.net->prompts(), {}, -1, -1, 0};
          },
          "the prompts in use, or None");
}

}  // namespace test3r::python
