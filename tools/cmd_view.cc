// test3r view: the browser page of a reconstruction folder (reconstruct, align or demo --out).

#include <spawn.h>

#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>

#include "commands.h"
#include "test3r/util/error.h"

namespace fs = std::filesystem;

extern char** environ;

namespace test3r::cli {

void RegisterView(CLI::App& app) {
  struct Args {
    std::string dir;
    bool open = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "view", "print the path of a reconstruction's browser page (viewer.html, demo: index.html)");
  cmd->add_option("dir", args->dir, "an output folder of reconstruct, align or demo")->required();
  cmd->add_flag("--open", args->open, "also open it in the default browser (xdg-open)");
  cmd->callback([args] {
    fs::path page = fs::path(args->dir) / "index.html";
    if (!fs::is_regular_file(page)) page = fs::path(args->dir) / "viewer.html";
    if (!fs::is_regular_file(page))
      Fail(args->dir, ": no viewer.html or index.html (written by reconstruct, align and demo)");
    const std::string path = fs::absolute(page).lexically_normal().string();
    std::cout << path << "\n";
    if (!args->open) return;
    pid_t pid = 0;
    char* argv[] = {const_cast<char*>("xdg-open"), const_cast<char*>(path.c_str()), nullptr};
    if (posix_spawnp(&pid, "xdg-open", nullptr, nullptr, argv, environ) != 0)
      Fail("cannot open a browser (no xdg-open): open ", path, " yourself");
  });
}

}  // namespace test3r::cli
