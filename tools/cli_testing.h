#pragma once

// The one way the CLI suites (tools/*_test.cc) run the test3r binary.

#include <string>

namespace test3r::cli::testing {

struct CliResult {
  int rc = -1;  // exit status, -1 when killed by a signal
  std::string out, err;
};

// The binary under test: $TEST3R_CLI when set (to test an installed binary), else the one built
// with these tests (the TEST3R_CLI_PATH compile definition); "" when neither.
std::string CliPath();

// Runs `test3r ARGS` through the shell, capturing stdout and stderr.
CliResult RunCli(const std::string& args);
// The same under a wrapper command (e.g. "strace -o F -e ..."), which receives the binary and ARGS.
CliResult RunCliUnder(const std::string& wrapper, const std::string& args);

// A failure as the CLI must report it: non-zero exit, exactly one line on stderr, containing
// `fragment`.
void ExpectOneLineError(const CliResult& result, const std::string& fragment);

// A file of the source tree ($TEST3R_SOURCE_DIR, set by CTest), e.g. "configs/small_random.json".
std::string SourceFile(const std::string& relative);
inline std::string SmallConfig() { return SourceFile("configs/small_random.json"); }

}  // namespace test3r::cli::testing

#define TEST3R_REQUIRE_CLI()                                     \
  do {                                                           \
    if (::test3r::cli::testing::CliPath().empty())               \
      GTEST_SKIP() << "no test3r binary: set TEST3R_CLI to one"; \
  } while (0)
