// The `test3r` Python module: numpy in and out over the native engine. This file holds the module
// itself, the error mapping, the conversions shared by the bindings, and `metrics`.

#include <pybind11/stl/filesystem.h>
#include <torch/torch.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <iomanip>
#include <opencv2/core.hpp>
#include <sstream>

#include "common.h"
#include "test3r/eval/metrics.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/util/error.h"

namespace test3r::python {

py::array ToNumpy(const at::Tensor& tensor) {
  at::Tensor t = tensor.detach().cpu();
  if (t.scalar_type() == torch::kHalf || t.scalar_type() == torch::kBFloat16)
    t = t.to(torch::kFloat32);
  t = t.contiguous();
  py::dtype dtype;
  switch (t.scalar_type()) {
    case torch::kFloat32:
      dtype = py::dtype::of<float>();
      break;
    case torch::kFloat64:
      dtype = py::dtype::of<double>();
      break;
    case torch::kUInt8:
      dtype = py::dtype::of<uint8_t>();
      break;
    case torch::kBool:
      dtype = py::dtype::of<bool>();
      break;
    case torch::kInt64:
      dtype = py::dtype::of<int64_t>();
      break;
    case torch::kInt32:
      dtype = py::dtype::of<int32_t>();
      break;
    default:
      throw std::runtime_error("test3r: no numpy dtype for a tensor of this type");
  }
  std::vector<py::ssize_t> shape(t.sizes().begin(), t.sizes().end());
  py::array out(dtype, shape);
  if (t.numel() > 0) std::memcpy(out.mutable_data(), t.data_ptr(), t.numel() * t.element_size());
  return out;
}

py::list ToNumpyList(const std::vector<at::Tensor>& tensors) {
  py::list out;
  for (const auto& t : tensors) out.append(ToNumpy(t));
  return out;
}

namespace {

bool IsPath(const py::handle& obj) {
  return py::isinstance<py::str>(obj) || py::hasattr(obj, "__fspath__");
}

std::string PathOf(const py::handle& obj) {
  return py::str(py::module_::import("os").attr("fspath")(obj)).cast<std::string>();
}

image::Image FromArray(const py::handle& obj, size_t index, const image::Resize& resize) {
  if (!py::isinstance<py::array>(obj))
    Fail("image ", index, ": expected a file path or an HxWx3 uint8 RGB array, got ",
         py::str(py::type::of(obj).attr("__name__")).cast<std::string>());
  const auto arr = py::reinterpret_borrow<py::array>(obj);
  if (!arr.dtype().is(py::dtype::of<uint8_t>()) || arr.ndim() != 3 || arr.shape(2) != 3)
    Fail("image ", index, ": expected an HxWx3 uint8 RGB array, got dtype ",
         py::str(arr.dtype()).cast<std::string>(), " shape ",
         py::str(py::tuple(arr.attr("shape"))).cast<std::string>());
  const auto pixels = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>(arr);
  const cv::Mat rgb(static_cast<int>(pixels.shape(0)), static_cast<int>(pixels.shape(1)), CV_8UC3,
                    const_cast<uint8_t*>(pixels.data()));
  return image::PreprocessRgb(rgb.clone(), resize);
}

}  // namespace

bool AllPaths(const std::vector<py::object>& inputs) {
  for (const auto& obj : inputs)
    if (!IsPath(obj)) return false;
  return true;
}

std::vector<std::string> Paths(const std::vector<py::object>& inputs) {
  std::vector<std::string> paths;
  for (const auto& obj : inputs) paths.push_back(PathOf(obj));
  return paths;
}

std::vector<image::Image> PrepareImages(const Model& m, const std::vector<py::object>& inputs,
                                        int size) {
  const image::Resize resize = recon::NetworkInput(m.net->config(), size);
  std::vector<image::Image> images;
  for (size_t i = 0; i < inputs.size(); ++i) {
    if (IsPath(inputs[i])) {
      images.push_back(recon::LoadImages({PathOf(inputs[i])}, resize)[0]);
    } else {
      images.push_back(FromArray(inputs[i], i, resize));
    }
  }
  return images;
}

void CheckInterrupt() {
  py::gil_scoped_acquire gil;
  if (PyErr_CheckSignals() != 0) throw py::error_already_set();
}

void Report(const py::object& progress, const char* stage, int done, int total, double loss) {
  CheckInterrupt();
  py::gil_scoped_acquire gil;
  if (progress.is_none() || (py::isinstance<py::bool_>(progress) && !progress.cast<bool>())) return;
  if (!py::isinstance<py::bool_>(progress)) {
    progress(stage, done, total, loss);
    return;
  }
  std::ostringstream line;
  line << "\r" << stage << " " << done << "/" << total;
  if (loss != 0) line << " loss " << std::setprecision(4) << loss;
  line << (done >= total ? "\n" : "");
  py::module_::import("sys").attr("stderr").attr("write")(line.str());
}

namespace {

// The keyword a library option name is spelled with in Python (tune's spelling; reconstruct
// rewrites the Test3R ones itself).
std::string Keyword(const std::string& option) {
  for (const char* prefix : {"align.", "inference.", "ttt."}) {
    if (option.rfind(prefix, 0) == 0) return option.substr(std::strlen(prefix));
  }
  return option;
}

// The library's wordings for a path that does not exist (errno's, and LoadModel's).
bool IsMissingFile(const std::string& message) {
  return message.find(std::strerror(ENOENT)) != std::string::npos ||
         message.rfind("weights not found: ", 0) == 0;
}

std::vector<eval::Point3> Cloud(const py::handle& obj, const char* name) {
  const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
  if (!a || a.ndim() != 2 || a.shape(1) != 3) Fail(name, ": expected an Nx3 array of points");
  if (a.shape(0) == 0) Fail(name, ": the point cloud is empty");
  std::vector<eval::Point3> pts(a.shape(0));
  const double* p = a.data();
  for (size_t i = 0; i < pts.size(); ++i) pts[i] = {p[3 * i], p[3 * i + 1], p[3 * i + 2]};
  return pts;
}

py::dict Metrics(const py::object& pred_points, const py::object& gt_points, double icp_threshold,
                 bool icp) {
  if (!(icp_threshold > 0)) FailOption("icp_threshold", icp_threshold, "must be > 0");
  const std::vector<eval::Point3> pred = Cloud(pred_points, "pred_points");
  const std::vector<eval::Point3> gt = Cloud(gt_points, "gt_points");
  eval::ReconstructionOptions options;
  options.icp_threshold = icp_threshold;
  options.icp = icp;
  eval::ReconstructionMetrics r;
  {
    py::gil_scoped_release nogil;
    r = eval::EvaluateReconstruction(pred, gt, options);
  }
  py::dict d;
  const auto values = r.TableMetrics();
  for (size_t k = 0; k < values.size(); ++k)
    d[eval::ReconstructionMetrics::kTableMetricNames[k]] = values[k];
  d["icp_fitness"] = r.icp_fitness;
  d["icp_inlier_rmse"] = r.icp_inlier_rmse;
  d["icp_transformation"] =
      py::cast(std::vector<double>(r.icp_transform.begin(), r.icp_transform.end()));
  d["pred_points"] = r.pred_points;
  d["gt_points"] = r.gt_points;
  return d;
}

}  // namespace

}  // namespace test3r::python

PYBIND11_MODULE(test3r, m) {
  namespace py = pybind11;
  using namespace test3r::python;
  m.doc() =
      "test3r: DUSt3R and Test3R (test-time prompt tuning) on a native LibTorch engine.\n\n"
      "Model loads a network once; Model.infer runs one pair, Model.tune tunes Test3R prompts,\n"
      "reconstruct() aligns a scene (Scene.export writes the CLI's files), metrics() scores a\n"
      "point cloud. Arrays are numpy; computations release the GIL and stop on Ctrl-C.";
  static py::handle error_type =
      py::exception<test3r::Error>(m, "Error", PyExc_ValueError).release();
  m.attr("Error").attr("__doc__") =
      "A bad input, file or option value (the CLI's one-line message). A ValueError.";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const test3r::OptionError& e) {
      PyErr_SetString(error_type.ptr(), e.Message(Keyword(e.option())).c_str());
    } catch (const test3r::Error& e) {
      PyErr_SetString(IsMissingFile(e.what()) ? PyExc_FileNotFoundError : error_type.ptr(),
                      e.what());
    }
  });

  RegisterModel(m);
  RegisterScene(m);

  m.def(
      "metrics", &Metrics, py::arg("pred_points"), py::arg("gt_points"),
      py::arg("icp_threshold") = test3r::eval::ReconstructionOptions().icp_threshold,
      py::arg("icp") = true,
      "Accuracy / Completion / normal consistency of pred_points against gt_points (Nx3 arrays),\n"
      "after point-to-point ICP (icp_threshold: max correspondence distance), as\n"
      "`test3r metrics --json`: acc, acc_med, comp, comp_med, nc1, nc1_med, nc2, nc2_med, nc,\n"
      "nc_med, icp_fitness, icp_inlier_rmse, icp_transformation (16 values, row-major),\n"
      "pred_points, gt_points.");
}
