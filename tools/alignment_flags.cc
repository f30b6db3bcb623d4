#include "alignment_flags.h"

#include "runtime_flags.h"
#include "test3r/recon/known_cameras.h"

namespace test3r::cli {

void AlignmentFlags::Resolve(recon::ReconstructOptions* options) const {
  if (!poses.empty()) options->known_cameras = recon::ReadCamerasJson(poses);
}

exporter::ExportOptions AlignmentFlags::Exports(const recon::ReconstructResult& r,
                                                const recon::ReconstructOptions& o) const {
  exporter::ExportOptions e = exports;
  e.min_conf_thr = o.align.min_conf_thr;
  e.pair_viewer = r.used_pair_viewer;
  e.viewer = !no_viewer;
  e.run_info = recon::DescribeRun(r, o);
  return e;
}

void AddAlignmentFlags(CLI::App& cmd, recon::ReconstructOptions* o, AlignmentFlags* f) {
  align::GlobalAlignOptions& a = o->align;
  cmd.add_option("--niter", a.niter, "global-alignment iterations")->capture_default_str();
  cmd.add_option("--schedule", a.schedule, "learning-rate schedule: cosine or linear")
      ->capture_default_str();
  cmd.add_option("--lr", a.lr, "Adam learning rate")->capture_default_str();
  cmd.add_option("--focal", o->focal,
                 "known focal in network pixels for every image, not optimised (0 = estimate)")
      ->capture_default_str();
  for (const char* name : {"niter", "schedule", "lr"})
    MapOption(cmd, std::string("align.") + name, "--" + std::string(name));
  MapOption(cmd, "focal", "--focal");
  if (f == nullptr) return;
  cmd.add_option("--min-conf-thr", a.min_conf_thr,
                 "confidence threshold of the masks (PnP pixels, exported points)")
      ->capture_default_str();
  cmd.add_option("--poses", f->poses,
                 "known cameras: a cameras.json as written by test3r (poses, K at network size)");
  cmd.add_flag("--clean-depth", o->clean_depth,
               "lower the confidence of points in front of more confident views "
               "(upstream clean_pointcloud)");
  cmd.add_flag("--mask-sky", o->mask_sky, "drop sky pixels (upstream's HSV sky segmentation)");
  cmd.add_option("--cam-size", f->exports.cam_size,
                 "camera frustum depth in scene.glb (0 = automatic)")
      ->capture_default_str();
  cmd.add_option("--colmap-points", f->exports.colmap_max_points,
                 "at most this many points in sparse/0/points3D.txt")
      ->capture_default_str();
  cmd.add_flag("--no-viewer", f->no_viewer, "do not write viewer.html (the browser page)");
  cmd.add_option("--viewer-points", f->exports.viewer_points,
                 "at most this many points in viewer.html (a uniform subsample above)")
      ->capture_default_str();
}

}  // namespace test3r::cli
