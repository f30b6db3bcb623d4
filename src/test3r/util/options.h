#pragma once

// A library option described once, beside the struct that holds it: its name, help text and the
// field it sets. Front ends (the CLI, the Python module) register these tables instead of
// restating every default and help string. No CLI library here.

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace test3r {

// The values a numeric option accepts: [min, max], or (min, max] when min_exclusive. NaN and
// infinities are never in range.
struct OptionRange {
  double min = 0;
  double max = 0;
  bool min_exclusive = false;

  bool Contains(double value) const;
  std::string Describe() const;  // "[0, 100000]", "(0, 1]"
};

struct OptionSpec {
  using Target = std::variant<bool*, int*, int64_t*, uint64_t*, float*, double*, std::string*,
                              std::vector<std::string>*, std::vector<double>*>;
  template <typename T>
  OptionSpec(std::string name, T* target, std::string help, std::string key = "")
      : name(std::move(name)), target(target), help(std::move(help)), key(std::move(key)) {}

  std::string name;  // "niter": the CLI spells it --niter (bool targets are switches)
  Target target;
  std::string help;
  // The name a library OptionError uses for this value ("align.niter"); empty: the same as name.
  std::string key;
  bool required = false;
  // Commands that share a name with another group (the alignment's lr and Test3R's lr) put a
  // prefix in front of the names marked here.
  bool prefixable = false;
  bool positional = false;   // an argument without a leading --
  bool show_default = true;  // print the default in --help
  int expected = 0;          // a vector target's exact count (0: any)
  // Every numeric option has one (the CLI refuses to register one without), except those marked
  // AnyValue (seeds: every value of the type is valid).
  std::optional<OptionRange> range;
  bool any_value = false;

  // Copies with one property changed, for tables written as initialiser lists.
  OptionSpec Required() const { return With(&OptionSpec::required, true); }
  OptionSpec NoDefault() const { return With(&OptionSpec::show_default, false); }
  OptionSpec Positional() const { return With(&OptionSpec::positional, true); }
  OptionSpec Count(int n) const { return With(&OptionSpec::expected, n); }
  OptionSpec Prefixable() const { return With(&OptionSpec::prefixable, true); }
  OptionSpec Range(double min, double max) const {
    return With(&OptionSpec::range, std::optional<OptionRange>(OptionRange{min, max, false}));
  }
  // (min, max]: a rate or a distance that must be positive.
  OptionSpec Above(double min, double max) const {
    return With(&OptionSpec::range, std::optional<OptionRange>(OptionRange{min, max, true}));
  }
  OptionSpec AnyValue() const { return With(&OptionSpec::any_value, true); }

  bool IsNumeric() const;
  // The help text with the range appended: "global-alignment iterations [0, 1000000]".
  std::string HelpWithRange() const;

 private:
  template <typename T>
  OptionSpec With(T OptionSpec::*field, T value) const {
    OptionSpec copy = *this;
    copy.*field = value;
    return copy;
  }
};

using OptionTable = std::vector<OptionSpec>;

// Appends `more` to `table`.
inline void Append(OptionTable* table, const OptionTable& more) {
  table->insert(table->end(), more.begin(), more.end());
}

// OptionError (the spec's key) for the first value outside its range, or non-finite.
void CheckRanges(const OptionTable& table);
// The same for a table built over a copy: Validate() functions of const option structs use this
// with their own table function.
template <typename Options, typename TableFn>
void CheckRangesOf(const Options& options, TableFn table_of) {
  Options copy = options;
  CheckRanges(table_of(&copy));
}

}  // namespace test3r
