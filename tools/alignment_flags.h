#pragma once

// The alignment and export flag group of reconstruct, align and eval.

#include <CLI/CLI.hpp>
#include <string>

#include "test3r/exporter/exporter.h"
#include "test3r/recon/reconstruct.h"

namespace test3r::cli {

struct AlignmentFlags {
  std::string poses;  // --poses cameras.json
  exporter::ExportOptions exports;
  bool no_viewer = false;
  // Applies --poses (read into options->known_cameras).
  void Resolve(recon::ReconstructOptions* options) const;
  // The export options of a finished run (threshold, pair viewer, the viewer's run info).
  exporter::ExportOptions Exports(const recon::ReconstructResult& result,
                                  const recon::ReconstructOptions& options) const;
};

// recon::AlignmentOptionTable, and with `exports` --poses, the export options and --no-viewer;
// `exports` null: only the optimiser's flags (eval).
void AddAlignmentFlags(CLI::App& cmd, recon::ReconstructOptions* options, AlignmentFlags* exports);

}  // namespace test3r::cli
