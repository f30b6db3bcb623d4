#pragma once

// Shared pieces of the Python module: the model handle, numpy conversions, image inputs, and the
// check that lets Ctrl-C stop long work. Every computation goes through the same library calls as
// the CLI (tools/cmd_*.cc), so the numbers are the same.

#include <ATen/core/Tensor.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <shared_mutex>
#include <string>
#include <vector>

#include "test3r/image/image.h"
#include "test3r/model/dust3r.h"
#include "test3r/model/runtime.h"
#include "test3r/ttt/tuner.h"

namespace test3r::python {

namespace py = pybind11;

// What serialises the calls on one Model (ModelAccess).
struct ModelLock {
  std::shared_timed_mutex mutex;
};

// A loaded network and where it runs (test3r.Model).
struct Model {
  model::Dust3r net{nullptr};
  model::RuntimeOptions runtime;
  std::shared_ptr<ModelLock> lock = std::make_shared<ModelLock>();
};

// Holds a Model for one call. kRead (infer, reconstruct, the prompts property) shares it with
// other reads; kWrite (tune, reconstruct(ttt=True), set_prompts, clear_prompts) has it alone, so
// no inference sees prompts being tuned. A call that finds it held in the other mode by another
// thread waits, with the GIL released and Ctrl-C still raising KeyboardInterrupt; a call made on
// the thread that holds it (from a progress callback) is an Error, except a read inside a read.
// Needs the GIL.
class ModelAccess {
 public:
  enum Mode { kRead, kWrite };
  ModelAccess(const Model& m, Mode mode, const char* call);
  ~ModelAccess();
  ModelAccess(const ModelAccess&) = delete;
  ModelAccess& operator=(const ModelAccess&) = delete;

 private:
  ModelLock* lock_;
  Mode mode_;
  bool nested_ = false;  // a read inside a read on this thread: nothing locked
};

// Puts the network's prompts back as they were when it was made, unless Keep() was called: tune and
// reconstruct(ttt=True) leave the Model's prompts untouched when they end with any exception
// (KeyboardInterrupt, an error raised by a progress callback, a diverged tuning).
class RestorePromptsUnlessKept {
 public:
  explicit RestorePromptsUnlessKept(model::Dust3r& net) : net_(net), saved_(net->prompts()) {}
  ~RestorePromptsUnlessKept() {
    if (!kept_) net_->set_prompts(saved_);
  }
  RestorePromptsUnlessKept(const RestorePromptsUnlessKept&) = delete;
  RestorePromptsUnlessKept& operator=(const RestorePromptsUnlessKept&) = delete;
  void Keep() { kept_ = true; }

 private:
  model::Dust3r& net_;
  model::Prompts saved_;  // the same tensor: tuning makes new ones and never writes into it
  bool kept_ = false;
};

// A CPU copy of `t` as a numpy array of the same dtype (float32/64, uint8, bool, int64).
py::array ToNumpy(const at::Tensor& t);
py::list ToNumpyList(const std::vector<at::Tensor>& tensors);

// Paths (str / os.PathLike) or HxWx3 uint8 RGB arrays, preprocessed for the model as the CLI does
// (recon::LoadImages for files, image::PreprocessRgb for arrays). Needs the GIL.
std::vector<image::Image> PrepareImages(const Model& m, const std::vector<py::object>& inputs,
                                        int size);
// True when every input is a path (then the CLI's own loader runs on all of them).
bool AllPaths(const std::vector<py::object>& inputs);
std::vector<std::string> Paths(const std::vector<py::object>& inputs);

// Called from progress callbacks while the GIL is released: takes the GIL, raises
// KeyboardInterrupt (py::error_already_set) if Ctrl-C was pressed.
void CheckInterrupt();
// CheckInterrupt, then the progress of a stage ("ttt", "inference", "alignment"): `progress` is
// None or False (nothing), True (a one-line counter on stderr) or a callable(stage, done, total,
// loss).
void Report(const py::object& progress, const char* stage, int done, int total, double loss);

// Test3R options from the keywords tune() and reconstruct(ttt=True) share; unset ones keep the
// library's defaults.
ttt::TuneOptions TuneKwargs(bool shallow, std::optional<double> lr, std::optional<int> epochs,
                            std::optional<int> accum, std::optional<int64_t> prompt_length,
                            std::optional<int> max_triplets, std::optional<uint64_t> seed,
                            const std::string& loss, const std::string& order,
                            bool distinct_sources, const std::string& memory);

void RegisterModel(py::module_& m);
void RegisterScene(py::module_& m);

}  // namespace test3r::python
