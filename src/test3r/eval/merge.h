#pragma once

// eval-merge: the outputs of `eval --shard K/N` runs (each with its own --out) joined into the
// outputs of one run over all scenes: the same summary.json, results.csv, table.txt and run.json,
// byte for byte, plus every scene's file and the shards' timings.csv and ttt.csv rows.

#include <string>
#include <vector>

#include "test3r/eval/runner.h"

namespace test3r::eval {

// A shard dir is an eval --out (holding <dataset>/run.json) or one <dataset> folder in it. Every
// dataset found is merged into out_dir/<dataset>/; the summaries are returned in dataset order.
// Error (one line, naming the shard dir or file) when a shard dir has no results or lacks a
// dataset another has, the shards' settings or scene lists differ, two shards hold the same scene,
// no shard holds a scene, a shard's scene file is missing or incomplete, or out_dir is a shard.
std::vector<EvalSummary> MergeShards(const std::vector<std::string>& shard_dirs,
                                     const std::string& out_dir);

}  // namespace test3r::eval
