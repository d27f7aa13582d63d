// Reading a JSON file: the one reader of the tree's JSON inputs (a
// diagnostics.json, a replay faults file). Errors name the file: "PATH:
// cannot read", or "PATH: " and the parser's message.
#pragma once

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "core/result.h"

namespace combwatch {

inline Result<nlohmann::json> ReadJsonFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) return Error{path.string() + ": cannot read"};
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    return Error{path.string() + ": " + e.what()};
  }
}

}  // namespace combwatch
