#pragma once

#include <string>

namespace test3r::testing {

// The shared fixtures folder: $TEST3R_SHARED (default ../shared, relative to the source tree).
// Returns "" when absent, so tests can GTEST_SKIP with a clear message.
std::string SharedDir();
std::string FixturesDir();
// Skips the current test when the shared folder is missing.
#define TEST3R_REQUIRE_FIXTURES()                                                            \
  do {                                                                                       \
    if (::test3r::testing::FixturesDir().empty())                                            \
      GTEST_SKIP() << "shared fixtures not found (set TEST3R_SHARED to the shared/ folder)"; \
  } while (0)

// A fresh temporary directory for one test.
std::string MakeTempDir(const std::string& prefix);

}  // namespace test3r::testing
