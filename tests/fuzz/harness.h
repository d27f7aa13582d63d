// Helpers shared by the libFuzzer targets: a scratch directory that lives as
// long as the fuzzing process and files written into it from fuzz input.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string_view>
#include <vector>

namespace combwatch::fuzz {

// A private directory under $TMPDIR (or /tmp), created on first use and
// removed when the process exits normally.
const std::filesystem::path& ScratchDir();

// Removes everything inside `dir`, keeping `dir` itself.
void ClearDirectory(const std::filesystem::path& dir);

// Writes `bytes` to `path`, replacing it; aborts on failure (a fuzzing
// harness that cannot write its input must not pretend to have run).
void WriteFile(const std::filesystem::path& path, std::string_view bytes);

// Splits `input` at every occurrence of `separator` (the separator is dropped).
std::vector<std::string_view> Split(std::string_view input, std::string_view separator);

}  // namespace combwatch::fuzz
