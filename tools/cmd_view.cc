// test3r view: the browser page of a reconstruction folder (reconstruct, align or demo --out).

#include <iostream>
#include <memory>

#include "commands.h"
#include "test3r/viewer/viewer.h"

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
    const std::string page = viewer::FindPage(args->dir);
    std::cout << page << "\n";
    if (args->open) viewer::OpenInBrowser(page);
  });
}

}  // namespace test3r::cli
