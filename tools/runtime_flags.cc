#include "runtime_flags.h"

#include <map>
#include <stdexcept>
#include <type_traits>
#include <variant>

namespace test3r::cli {

namespace {
std::map<const CLI::App*, std::map<std::string, std::string>>& OptionFlags() {
  static std::map<const CLI::App*, std::map<std::string, std::string>> flags;
  return flags;
}

// The ranged options of each command, checked as soon as its flags are parsed: before any file
// is read or any work starts.
std::map<CLI::App*, OptionTable>& RangedOptions() {
  static std::map<CLI::App*, OptionTable> ranged;
  return ranged;
}
}  // namespace

void MapOption(const CLI::App& app, const std::string& option, const std::string& flag) {
  OptionFlags()[&app][option] = flag;
}

std::string FlagFor(const CLI::App& root, const std::string& option) {
  for (const CLI::App* app : root.get_subcommands()) {
    const auto& flags = OptionFlags()[app];
    const auto it = flags.find(option);
    if (it != flags.end()) return it->second;
  }
  return option;
}

void AddOptions(CLI::App& app, const OptionTable& table, const std::string& prefix) {
  for (const OptionSpec& spec : table) {
    if (spec.IsNumeric() && !spec.range && !spec.any_value)
      throw std::logic_error("option " + spec.name + " has no documented range");
    const std::string flag =
        spec.positional ? spec.name : "--" + (spec.prefixable ? prefix : "") + spec.name;
    CLI::Option* option = std::visit(
        [&](auto* target) {
          if constexpr (std::is_same_v<decltype(target), bool*>)
            return app.add_flag(flag, *target, spec.help);
          else
            return app.add_option(flag, *target, spec.HelpWithRange());
        },
        spec.target);
    const bool is_list = std::holds_alternative<std::vector<std::string>*>(spec.target) ||
                         std::holds_alternative<std::vector<double>*>(spec.target);
    if (is_list) option->delimiter(',');
    if (spec.expected > 0) option->expected(spec.expected);
    if (spec.required) option->required();
    if (spec.show_default && !std::holds_alternative<bool*>(spec.target))
      option->capture_default_str();
    MapOption(app, spec.key.empty() ? spec.name : spec.key, flag);
    if (spec.range) {
      auto& ranged = RangedOptions();
      if (!ranged.count(&app))
        app.parse_complete_callback([&app] { CheckRanges(RangedOptions()[&app]); });
      ranged[&app].push_back(spec);
    }
  }
}

void AddModelFlags(CLI::App& app, ModelSource* s, model::RuntimeOptions* runtime) {
  auto* w = app.add_option(
      "--weights", s->weights,
      "model directory (model.safetensors + config.json), .safetensors file, or official .pth");
  auto* r = app.add_option("--random-init", s->random_init,
                           "build this config.json architecture with random weights");
  app.add_option("--init-seed", s->seed, "seed of --random-init")->capture_default_str();
  w->excludes(r);
  if (runtime != nullptr) AddOptions(app, model::RuntimeOptionTable(runtime));
}

}  // namespace test3r::cli
