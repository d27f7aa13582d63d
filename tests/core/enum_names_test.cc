// core/enum_names.h and the tables of the core enums: every value has one
// name, every name reads back as its value, nothing else reads.
#include "core/enum_names.h"

#include <set>
#include <string>

#include <gtest/gtest.h>

#include "core/image/preprocess.h"
#include "core/mapping/map_graph.h"
#include "core/registration/weights.h"

namespace combwatch {
namespace {

template <typename E>
void ExpectRoundTrip(size_t expected_values) {
  const std::vector<E> all = AllOf<E>();
  EXPECT_EQ(all.size(), expected_values);
  std::set<std::string> names;
  for (E v : all) {
    const std::string name = NameOf(v);
    EXPECT_NE(name, "?");
    EXPECT_TRUE(names.insert(name).second) << name << " names two values";
    EXPECT_EQ(EnumFromName<E>(name), std::optional<E>(v)) << name;
  }
  EXPECT_EQ(EnumFromName<E>(""), std::nullopt);
  EXPECT_EQ(EnumFromName<E>("no-such-value"), std::nullopt);
  EXPECT_EQ(NameOf(static_cast<E>(250)), std::string("?"));
}

TEST(EnumNames, CoreEnumsRoundTrip) {
  ExpectRoundTrip<WeightScheme>(3);
  ExpectRoundTrip<ContrastMethod>(3);
  ExpectRoundTrip<PairKind>(2);
}

TEST(EnumNames, SpellingIsExactAndListsReadWell) {
  EXPECT_EQ(EnumFromName<WeightScheme>("Distance"), std::nullopt);
  EXPECT_EQ(EnumFromName<WeightScheme>("distance "), std::nullopt);
  EXPECT_EQ(EnumNameList<WeightScheme>(), "none, binary or distance");
  EXPECT_EQ(EnumNameList<PairKind>(" | "), "intra | inter");
  WeightScheme w = WeightScheme::kNone;
  EXPECT_TRUE(ParseWeightScheme("binary", &w));
  EXPECT_EQ(w, WeightScheme::kBinary);
  EXPECT_FALSE(ParseWeightScheme("bin", &w));
  EXPECT_EQ(w, WeightScheme::kBinary);  // untouched on failure
  static_assert(NameOf(PairKind::kInter)[0] == 'i');  // usable at compile time
}

}  // namespace
}  // namespace combwatch
