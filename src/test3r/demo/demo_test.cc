#include "test3r/demo/demo.h"

#include <gtest/gtest.h>

#include <string>

namespace test3r::demo {
namespace {

TEST(DemoTable, ShowsDepthColumnsAndTheConstantDepthReference) {
  DemoResult result;
  DemoRun run;
  run.label = "DUSt3R";
  run.ok = true;
  run.metrics.acc = 0.25;
  run.metrics.nc = 0.5;
  run.depth.abs_rel = 0.125;
  run.depth.delta_1_25 = 0.75;
  result.runs.push_back(run);
  run.label = "DUSt3R + Test3R";
  run.ok = false;
  result.runs.push_back(run);
  result.constant_depth.abs_rel = 0.205;
  result.constant_depth.delta_1_25 = 0.643;

  const std::string table = FormatDemoTable(result);
  EXPECT_NE(table.find("method                  Acc  Acc-med     Comp Comp-med       NC   NC-med"
                       "   AbsRel   d<1.25\n"),
            std::string::npos)
      << table;
  EXPECT_NE(table.find("DUSt3R               0.2500   0.0000   0.0000   0.0000   0.5000   0.0000"
                       "   0.1250   0.7500\n"),
            std::string::npos)
      << table;
  EXPECT_NE(table.find("DUSt3R + Test3R  (failed)\n"), std::string::npos) << table;
  EXPECT_NE(table.find("constant depth            -        -        -        -        -        -"
                       "   0.2050   0.6430\n"),
            std::string::npos)
      << table;
}

TEST(DemoTable, TheReferenceIsNaNBeforeAnyRunIsScored) {
  const std::string table = FormatDemoTable(DemoResult());
  EXPECT_NE(table.find("constant depth"), std::string::npos) << table;
  EXPECT_NE(table.find("nan"), std::string::npos) << table;
}

}  // namespace
}  // namespace test3r::demo
