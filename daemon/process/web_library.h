// Where the front-end libraries fetched by the combwatch_web target are: the
// build tree (web/<name>/ next to the binary), the installed share tree
// (share/combwatch/web/<name>/), or $COMBWATCH_WEB_DIR/<name>. For the
// binaries (the map viewer and the report's plots).
#pragma once

#include <filesystem>
#include <string>

#include "core/result.h"

namespace combwatch {

// The first candidate folder that holds `required_file`; an error naming
// every folder looked in.
Result<std::filesystem::path> FindWebLibrary(const std::string& name, const std::string& required_file);

}  // namespace combwatch
