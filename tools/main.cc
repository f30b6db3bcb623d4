// test3r: DUSt3R + Test3R from the command line. Each subcommand lives in its own cmd_*.cc and only
// calls library APIs.

#include <c10/util/Exception.h>

#include <CLI/CLI.hpp>
#include <iostream>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/model/runtime.h"
#include "test3r/util/error.h"
#include "test3r/util/threads.h"

int main(int argc, char** argv) {
  test3r::EnsurePassiveOpenMpWait(argv);
  CLI::App app{
      "test3r: dense 3D reconstruction from unposed photos (DUSt3R) with test-time prompt tuning "
      "(Test3R)"};
  app.set_version_flag("--version", [] {
    return std::string("test3r ") + TEST3R_VERSION + "\n" + test3r::model::DescribeLibTorch();
  });
  app.require_subcommand(1);
  test3r::cli::RegisterCommands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e);
    std::cerr << "test3r: error: " << e.what() << " (see --help)\n";  // one line, not CLI11's two
    return e.get_exit_code();
  } catch (const test3r::OptionError& e) {
    std::cerr << "test3r: error: " << e.Message(test3r::cli::FlagFor(app, e.option())) << "\n";
    return 1;
  } catch (const test3r::Error& e) {
    std::cerr << "test3r: error: " << e.what() << "\n";
    return 1;
  } catch (const c10::Error& e) {
    std::cerr << "test3r: error: " << e.what_without_backtrace() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "test3r: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
