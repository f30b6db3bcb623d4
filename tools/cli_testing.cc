#include "cli_testing.h"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace test3r::cli::testing {

std::string CliPath() {
  if (const char* env = std::getenv("TEST3R_CLI")) return env;
#ifdef TEST3R_CLI_PATH
  return TEST3R_CLI_PATH;
#else
  return "";
#endif
}

CliResult RunCli(const std::string& args) { return RunCliUnder("", args); }

CliResult RunCliUnder(const std::string& wrapper, const std::string& args) {
  const std::string dir = test3r::testing::MakeTempDir("t3cli");
  const std::string out = dir + "/out", err = dir + "/err";
  const std::string command = (wrapper.empty() ? "" : wrapper + " ") + CliPath() + " " + args;
  const int status = std::system((command + " >" + out + " 2>" + err).c_str());
  CliResult r;
  r.rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = ReadFile(out);
  r.err = ReadFile(err);
  std::filesystem::remove_all(dir);
  return r;
}

void ExpectOneLineError(const CliResult& r, const std::string& fragment) {
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find(fragment), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

std::string SourceFile(const std::string& relative) {
  const char* src = std::getenv("TEST3R_SOURCE_DIR");
  return std::string(src ? src : ".") + "/" + relative;
}

}  // namespace test3r::cli::testing
