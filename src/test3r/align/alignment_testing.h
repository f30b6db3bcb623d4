#pragma once

// Test-only helpers shared by the align, pose and recon test binaries (header only; not used by
// the libraries): the ga_synthetic fixture and camera comparisons.

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <string>
#include <utility>
#include <vector>

#include "test3r/align/geometry.h"
#include "test3r/align/global_aligner.h"
#include "test3r/io/safetensors.h"
#include "test3r/util/testing.h"

namespace test3r::align::testing {

inline std::string GaFixturePath() {
  return test3r::testing::FixturesDir() + "/ga_synthetic/ga.safetensors";
}

// The fixture's pairwise predictions (input.*), optionally restricted to some edge indices.
inline PairPredictions GaInputs(const io::TensorFile& f, const std::vector<int>& subset = {}) {
  PairPredictions all = PairPredictions::FromStacked(
      f.at("input.edges"), f.at("input.pred1_pts3d"), f.at("input.conf1"),
      f.at("input.pred2_pts3d_in_other_view"), f.at("input.conf2"));
  if (subset.empty()) return all;
  PairPredictions out;
  for (int e : subset) {
    out.edges.push_back(all.edges[e]);
    out.pts3d_i.push_back(all.pts3d_i[e]);
    out.conf_i.push_back(all.conf_i[e]);
    out.pts3d_j.push_back(all.pts3d_j[e]);
    out.conf_j.push_back(all.conf_j[e]);
  }
  return out;
}

// The fixture file, loaded once per test suite; tests skip where the fixtures are absent.
class GaFixture : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    at::set_num_threads(1);
    if (!test3r::testing::FixturesDir().empty())
      file_ = new io::TensorFile(io::LoadSafetensors(GaFixturePath()));
  }
  static void TearDownTestSuite() {
    delete file_;
    file_ = nullptr;
  }
  void SetUp() override { TEST3R_REQUIRE_FIXTURES(); }
  static const io::TensorFile& f() { return *file_; }
  static inline io::TensorFile* file_ = nullptr;
};

inline const char* const kRawNames[] = {"pw_poses",     "pw_adaptors", "im_poses",
                                        "im_depthmaps", "im_focals",   "im_pp"};

// Loads prefix + "raw." + name for every raw parameter (e.g. prefix "cosine.init.").
inline void LoadRaw(GlobalAligner& aligner, const io::TensorFile& f, const std::string& prefix) {
  for (const char* name : kRawNames) aligner.SetRaw(name, f.at(prefix + "raw." + name));
}

inline double MaxAbs(const at::Tensor& a) { return a.abs().max().item<double>(); }
inline double MaxAbsDiff(const at::Tensor& a, const at::Tensor& b) {
  return (a.to(at::kDouble).cpu() - b.to(at::kDouble).cpu()).abs().max().item<double>();
}
// max |a - b| / |b| elementwise.
inline double MaxRelDiff(const at::Tensor& a, const at::Tensor& b) {
  const at::Tensor bd = b.to(at::kDouble).cpu();
  return ((a.to(at::kDouble).cpu() - bd).abs() / bd.abs()).max().item<double>();
}

// Diagonal of the bounding box of points [..., 3].
inline double Extent(const at::Tensor& pts) {
  const at::Tensor p = pts.reshape({-1, 3}).to(at::kDouble).cpu();
  return (std::get<0>(p.max(0)) - std::get<0>(p.min(0))).norm().item<double>();
}

struct CameraErrors {
  double max_center = 0;   // max camera-centre distance
  double max_rot_deg = 0;  // max rotation difference
};

// Per-camera differences of two [n, 4, 4] cam-to-world sets expressed in the same frame.
inline CameraErrors CompareCameras(const at::Tensor& a, const at::Tensor& b) {
  CameraErrors err;
  const at::Tensor pa = a.to(at::kDouble).cpu(), pb = b.to(at::kDouble).cpu();
  for (int64_t i = 0; i < pa.size(0); ++i) {
    const double dc = (pa[i].narrow(0, 0, 3).select(1, 3) - pb[i].narrow(0, 0, 3).select(1, 3))
                          .norm()
                          .item<double>();
    err.max_center = std::max(err.max_center, dc);
    err.max_rot_deg = std::max(err.max_rot_deg, RotationAngleDeg(pa[i], pb[i]));
  }
  return err;
}

// Moves cameras a into b's frame with the similarity that best maps a's centres (and points along
// the optical axes, so that rotations count too) onto b's, then compares them.
inline CameraErrors CompareCamerasSim3(const at::Tensor& a, const at::Tensor& b) {
  const at::Tensor pa = a.to(at::kDouble).cpu(), pb = b.to(at::kDouble).cpu();
  auto centres_and_axes = [](const at::Tensor& p, double eps) {
    const at::Tensor c = p.narrow(1, 0, 3).select(2, 3);
    return at::cat({c, c + eps * p.narrow(1, 0, 3).select(2, 2)});
  };
  const double ea = Extent(pa.narrow(1, 0, 3).select(2, 3)) / 10;
  const double eb = Extent(pb.narrow(1, 0, 3).select(2, 3)) / 10;
  const Similarity sim =
      RigidPointsRegistration(centres_and_axes(pa, ea), centres_and_axes(pb, eb));
  at::Tensor moved = pa.clone();
  for (int64_t i = 0; i < pa.size(0); ++i) {
    moved[i].narrow(0, 0, 3).narrow(1, 0, 3).copy_(
        sim.rotation.mm(pa[i].narrow(0, 0, 3).narrow(1, 0, 3)));
    moved[i].narrow(0, 0, 3).select(1, 3).copy_(
        sim.scale * sim.rotation.mv(pa[i].narrow(0, 0, 3).select(1, 3)) + sim.translation);
  }
  return CompareCameras(moved, pb);
}

}  // namespace test3r::align::testing
