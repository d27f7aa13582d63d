#include "tests/support/fused_map.h"

#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace combwatch::testing {

namespace fs = std::filesystem;

std::optional<fs::path> ExpectFusedMapOfTwo(const fs::path& state, const std::string& newest, double offset_x_px,
                                            const std::string& log) {
  EXPECT_NE(log.find("fused map of the last 2 scans"), std::string::npos) << log;
  std::optional<fs::path> fused;
  std::error_code ec;
  for (fs::directory_iterator it(state / "maps", ec), end; !ec && it != end; it.increment(ec))
    if (it->path().filename().string().rfind("fused-", 0) == 0) fused = it->path();
  EXPECT_TRUE(fused) << log;
  if (!fused) return std::nullopt;
  EXPECT_EQ(fused->filename().string().find(".partial"), std::string::npos);
  std::ifstream in(*fused / "fuse.json");
  std::stringstream text;
  text << in.rdbuf();
  const auto j = nlohmann::json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
  EXPECT_FALSE(j.is_discarded()) << *fused / "fuse.json";
  if (j.is_discarded() || !j.contains("maps") || j["maps"].size() != 2) {
    ADD_FAILURE() << "fuse.json does not hold two maps: " << text.str();
    return fused;
  }
  EXPECT_NE(j["maps"][0]["map"].get<std::string>().find(newest), std::string::npos) << "the newest map first";
  EXPECT_TRUE(j["maps"][1]["registered"].get<bool>()) << j.dump();
  EXPECT_NEAR(j["maps"][1]["offset_px"][0].get<double>(), offset_x_px, 3) << j.dump();
  EXPECT_TRUE(fs::exists(*fused / "fused.dzi"));
  return fused;
}

}  // namespace combwatch::testing
