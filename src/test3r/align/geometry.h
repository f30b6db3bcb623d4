#pragma once

// Geometry helpers of DUSt3R's global alignment (dust3r/utils/geometry.py, cloud_opt/commons.py,
// post_process.py and the few RoMa functions it uses). All functions are batched over leading
// dimensions where it makes sense, keep the input dtype/device and are differentiable unless noted.

#include <ATen/core/Tensor.h>

namespace test3r::align {

// sign(x) * expm1(|x|) and its inverse sign(x) * log1p(|x|) (commons.signed_expm1 / signed_log1p).
at::Tensor SignedExpm1(const at::Tensor& x);
at::Tensor SignedLog1p(const at::Tensor& x);

// Unit quaternion [..., 4] in XYZW order -> rotation matrix [..., 3, 3] (RoMa's
// unitquat_to_rotmat; the quaternion is used as given, normalise it first).
at::Tensor QuatToRotmat(const at::Tensor& quat);
// Rotation matrix [..., 3, 3] -> unit quaternion [..., 4] (XYZW), scipy's algorithm (the
// largest of (R00, R11, R22, trace) picks the branch; the sign is not canonicalised). Not
// differentiable.
at::Tensor RotmatToQuat(const at::Tensor& rotmat);

// Raw pose parameters [N, >=7] = (qx, qy, qz, qw, t'x, t'y, t'z, ...) -> homogeneous [N, 4, 4]
// [[R(q/|q|), signed_expm1(t')], [0, 0, 0, 1]] (BasePCOptimizer._get_poses).
at::Tensor RawToPoses(const at::Tensor& raw);
// The inverse for one rigid pose: [4,4] (or R [3,3], t [3]) -> (q [4], signed_log1p(t / scale)).
at::Tensor PoseToRaw(const at::Tensor& rotmat, const at::Tensor& translation, double scale = 1);

// A similarity y = s * R * x + t.
struct Similarity {
  at::Tensor rotation;     // [3, 3]
  at::Tensor translation;  // [3]
  double scale = 1;
  // [[s * R, t], [0, 0, 0, 1]] as a float32 CPU tensor (upstream's sRT_to_4x4); with_scale false
  // gives the rigid part [[R, t], [0, 0, 0, 1]].
  at::Tensor Matrix(bool with_scale = true) const;
};

// Weighted rigid registration with scale (roma.rigid_points_registration, compute_scaling):
// weights are normalised to sum 1, x and y are centred on their weighted means, M = sum w y x^T,
// R = special Procrustes of M (flip the last singular vector when det < 0), s = (sum of the signed
// singular values) / (weighted variance of x), t = mean(y) - s R mean(x). Without weights every
// point weighs 1/N. Computed in float64; results on the CPU in float64.
// x, y: [N, 3] (any leading shape that flattens to [N, 3]); weights: [N] or undefined.
Similarity RigidPointsRegistration(const at::Tensor& x, const at::Tensor& y,
                                   const at::Tensor& weights = at::Tensor(),
                                   bool compute_scaling = true);

// Applies homogeneous transforms [..., 4, 4] to points [..., 3] (the leading dims of the points
// beyond the transform's batch dims are broadcast, like upstream's geotrf).
at::Tensor Geotrf(const at::Tensor& transform, const at::Tensor& pts);
// Inverse of (a batch of) 4x4 matrices.
at::Tensor InvertPose(const at::Tensor& pose);

// Pixel grid [H, W, 2] with grid[j, i] = (i, j) (upstream xy_grid), float32.
at::Tensor XyGrid(int64_t width, int64_t height, const at::TensorOptions& options);

// Pinhole back-projection of a depth map [H, W] with focal f and principal point (cx, cy):
// [H, W, 3] = depth * ((u - cx) / f, (v - cy) / f, 1) in camera coordinates; with cam_to_world
// [4, 4] given, the points are moved to the world frame.
at::Tensor DepthmapToPts3d(const at::Tensor& depth, double focal, double cx, double cy,
                           const at::Tensor& cam_to_world = at::Tensor());

// Focal from a camera-frame point map (post_process.estimate_focal_knowing_depth, 'weiszfeld'):
// closed-form L2 init then `iterations` re-weighted least-squares steps minimising
// sum |pixel - pp - f (x, y) / z|. pts3d [B, H, W, 3], pp [B, 2] or [2] -> [B] (same dtype).
at::Tensor EstimateFocalWeiszfeld(const at::Tensor& pts3d, const at::Tensor& pp,
                                  int iterations = 10);
// One [H, W, 3] point map with principal point (W/2, H/2) (init_im_poses.estimate_focal).
double EstimateFocal(const at::Tensor& pts3d);

// Rotation angle (degrees) between two rotation matrices [3, 3] (or the rotation blocks of poses).
double RotationAngleDeg(const at::Tensor& r1, const at::Tensor& r2);

}  // namespace test3r::align
