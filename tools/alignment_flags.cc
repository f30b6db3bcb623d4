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
  AddOptions(cmd, recon::AlignmentOptionTable(o, f != nullptr));
  if (f == nullptr) return;
  cmd.add_option("--poses", f->poses,
                 "known cameras: a cameras.json as written by test3r (poses, K at network size)");
  AddOptions(cmd, exporter::ExportOptionTable(&f->exports));
  cmd.add_flag("--no-viewer", f->no_viewer, "do not write viewer.html (the browser page)");
}

}  // namespace test3r::cli
