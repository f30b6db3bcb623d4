// test3r eval-merge: the outputs of `eval --shard K/N` runs joined into those of one whole run.

#include <iostream>
#include <memory>

#include "commands.h"
#include "test3r/eval/merge.h"

namespace test3r::cli {

void RegisterEvalMerge(CLI::App& app) {
  auto out = std::make_shared<std::string>();
  auto shards = std::make_shared<std::vector<std::string>>();
  CLI::App* cmd = app.add_subcommand(
      "eval-merge", "join the --out folders of eval --shard K/N runs into the tables of one run");
  cmd->add_option("out", *out, "output folder (as eval --out)")->required();
  cmd->add_option("shards", *shards, "the shards' eval --out folders")->required();
  cmd->callback([out, shards] {
    for (const eval::EvalSummary& s : eval::MergeShards(*shards, *out))
      std::cout << eval::DescribeSummary(s, *out);
  });
}

}  // namespace test3r::cli
