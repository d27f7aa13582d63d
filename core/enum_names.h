// The names of an enumeration, in one table beside the enumeration.
//
// Every enum whose values are written or read as words (config keys, JSON
// fields, metric labels, command-line options) declares its table once, next
// to its definition, and an EnumNames overload that returns it:
//
//   enum class WeightScheme { kNone, kBinary, kDistance };
//   inline constexpr EnumName<WeightScheme> kWeightSchemeNames[] = {
//       {WeightScheme::kNone, "none"}, {WeightScheme::kBinary, "binary"}, {WeightScheme::kDistance, "distance"}};
//   constexpr std::span<const EnumName<WeightScheme>> EnumNames(WeightScheme) { return kWeightSchemeNames; }
//
// NameOf, EnumFromName, EnumNameList and AllOf find it by argument-dependent
// lookup, so the config reader, the JSON readers and the exporters share one
// spelling of each value and one way to parse it.
#pragma once

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace combwatch {

template <typename E>
struct EnumName {
  E value;
  const char* name;
};

// The name of v; "?" for a value outside the table.
template <typename E>
constexpr const char* NameOf(E v) {
  for (const auto& e : EnumNames(E{})) {
    if (e.value == v) return e.name;
  }
  return "?";
}

// The value named `name` (exact spelling), nullopt for any other word.
template <typename E>
constexpr std::optional<E> EnumFromName(std::string_view name) {
  for (const auto& e : EnumNames(E{})) {
    if (name == e.name) return e.value;
  }
  return std::nullopt;
}

// *out = the value named `name`; false (and *out untouched) for any other
// word or a null out. The body of every ParseX of the tree.
template <typename E>
constexpr bool ParseEnum(std::string_view name, E* out) {
  const std::optional<E> v = EnumFromName<E>(name);
  if (!v || !out) return false;
  *out = *v;
  return true;
}

// "none, binary or distance": for error messages and --help.
template <typename E>
std::string EnumNameList(std::string_view last_separator = " or ") {
  const auto names = EnumNames(E{});
  std::string out;
  for (size_t k = 0; k < names.size(); ++k) {
    if (k) out += k + 1 == names.size() ? std::string(last_separator) : std::string(", ");
    out += names[k].name;
  }
  return out;
}

// Every value, in the table's order (known label sets, exhaustive tests).
template <typename E>
std::vector<E> AllOf() {
  std::vector<E> out;
  for (const auto& e : EnumNames(E{})) out.push_back(e.value);
  return out;
}

}  // namespace combwatch
