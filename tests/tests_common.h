// Helpers shared by the test executables.
#pragma once

#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>

namespace combwatch::testing {

// ../shared/data/beesbook next to the checkout (or $COMBWATCH_SHARED/data/beesbook);
// nullopt when absent, so tests that need it can GTEST_SKIP().
std::optional<std::filesystem::path> BeesbookDir();

// A fresh empty directory under the build tree for one test; removed at exit
// unless COMBWATCH_KEEP_TEST_DIRS is set.
std::filesystem::path TempDir(const std::string& name);

// Sends `request` as it is to 127.0.0.1:port and returns everything the
// server sends back until it closes (empty on a connection failure).
std::string RawHttp(int port, const std::string& request);

// The map candidate pairs (intra- plus inter-row) of every `--preset small`
// scan (3 rows of 8 frames; seeds change bees and errors, not the geometry):
// read from the expectations of the regression scan sim-can
// (tests/regression/expected/sim-can/map/report.json), so that tests which
// count chunks or pairs of a small scan follow one checked-in figure.
size_t SmallPresetMapCandidates();

// Runs the built combwatch with `args` (one shell word string, output
// discarded); its exit status, -1 when it did not exit normally.
int RunCombwatch(const std::string& args);

// Path of a built binary (e.g. "combwatch") in the build tree.
std::filesystem::path BinaryPath(const std::string& name);

}  // namespace combwatch::testing
