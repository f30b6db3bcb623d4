#include "test3r/util/options.h"

#include <cmath>
#include <sstream>
#include <type_traits>

#include "test3r/util/error.h"

namespace test3r {
namespace {

std::string FormatBound(double v) {
  std::ostringstream s;
  if (std::abs(v) < 1e15 && v == std::floor(v))
    s << static_cast<int64_t>(v);  // 1000000, not 1e+06
  else
    s << v;
  return s.str();
}

}  // namespace

bool OptionRange::Contains(double value) const {
  if (!std::isfinite(value)) return false;
  const bool above = min_exclusive ? value > min : value >= min;
  return above && value <= max;
}

std::string OptionRange::Describe() const {
  return (min_exclusive ? "(" : "[") + FormatBound(min) + ", " + FormatBound(max) + "]";
}

bool OptionSpec::IsNumeric() const {
  return !std::holds_alternative<bool*>(target) && !std::holds_alternative<std::string*>(target) &&
         !std::holds_alternative<std::vector<std::string>*>(target);
}

std::string OptionSpec::HelpWithRange() const {
  if (!range) return help;
  return help + " " + range->Describe();
}

void CheckRanges(const OptionTable& table) {
  for (const OptionSpec& spec : table) {
    if (!spec.range) continue;
    const OptionRange& range = *spec.range;
    const std::string& key = spec.key.empty() ? spec.name : spec.key;
    auto check = [&](const auto& value) {
      if (!range.Contains(static_cast<double>(value)))
        FailOption(key, value, "must be in ", range.Describe());
    };
    std::visit(
        [&](auto* target) {
          using T = std::remove_pointer_t<decltype(target)>;
          if constexpr (std::is_same_v<T, std::vector<double>>) {
            for (double v : *target) check(v);
          } else if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
            check(*target);
          }
        },
        spec.target);
  }
}

}  // namespace test3r
