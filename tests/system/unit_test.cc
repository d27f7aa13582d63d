// CI checks of what a robot PC gets from `cmake --install`: the unit passes
// `systemd-analyze verify`, scores <= 2.5 in `systemd-analyze security
// --offline=true`, and every file lands where systemd, udev and sysctl look.
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>

#include <gtest/gtest.h>

#include "daemon/config/config.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {

namespace fs = std::filesystem;

constexpr double kMaxExposure = 2.5;

struct CommandResult {
  int status = -1;  // exit status, -1 when it did not exit normally
  std::string output;  // stdout and stderr
};

CommandResult RunShell(const std::string& command) {
  CommandResult r;
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) r.output.append(buf, n);
  const int status = ::pclose(pipe);
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// For the shell: 'text', with ' as '\''.
std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out += "'\\''";
    else out += c;
  }
  out += '\'';
  return out;
}

std::string ReadText(const fs::path& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void WriteText(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

bool HaveSystemdAnalyze() { return RunShell("command -v systemd-analyze").status == 0; }

const fs::path kConfiguredUnit = fs::path(COMBWATCH_BINARY_DIR) / "systemd/combwatchd.service";
const std::string kExecStart = std::string(COMBWATCH_INSTALL_FULL_BINDIR) + "/combwatchd";

bool IsExecutable(const fs::path& p) { return ::access(p.c_str(), X_OK) == 0 && fs::is_regular_file(p); }

// verify wants ExecStart= to name an executable that exists: the built
// combwatchd when there is one, else the combwatch CLI, else /bin/true.
fs::path ExistingBinary() {
  for (const char* name : {"combwatchd", "combwatch"}) {
    if (IsExecutable(testing::BinaryPath(name))) return testing::BinaryPath(name);
  }
  return "/bin/true";
}

// A copy of `unit_text` in `dir` whose ExecStart binary exists.
fs::path VerifiableCopy(const fs::path& dir, const std::string& unit_text, const fs::path& binary) {
  std::string text = unit_text;
  const size_t at = text.find(kExecStart + " ");
  if (at != std::string::npos) text.replace(at, kExecStart.size(), binary.string());
  const fs::path copy = dir / "combwatchd.service";
  WriteText(copy, text);
  return copy;
}

// Exit status 0 and nothing said about the unit file (systemd-analyze
// reports bad settings as "FILE:LINE: ..., ignoring" and still exits 0).
::testing::AssertionResult VerifyClean(const fs::path& unit) {
  const CommandResult r = RunShell("systemd-analyze verify " + Quote(unit.string()));
  if (r.status != 0) return ::testing::AssertionFailure() << "exit " << r.status << ":\n" << r.output;
  if (r.output.find(unit.filename().string()) != std::string::npos) {
    return ::testing::AssertionFailure() << "warnings about the unit:\n" << r.output;
  }
  return ::testing::AssertionSuccess();
}

// "→ Overall exposure level for combwatchd.service: 1.6 OK 🙂"
std::optional<double> Exposure(const fs::path& unit, std::string* output) {
  const CommandResult r = RunShell("systemd-analyze security --offline=true --no-pager " + Quote(unit.string()));
  *output = r.output;
  std::smatch m;
  if (!std::regex_search(r.output, m, std::regex(R"(Overall exposure level for [^:]+: ([0-9]+\.[0-9]+))"))) {
    return std::nullopt;
  }
  return std::stod(m[1]);
}

TEST(SystemdUnit, IsConfiguredWithTheInstalledBinaryAndConfig) {
  const std::string unit = ReadText(kConfiguredUnit);
  ASSERT_FALSE(unit.empty()) << kConfiguredUnit;
  EXPECT_NE(unit.find("\nExecStart=" + kExecStart + " --config /etc/combwatch/combwatchd.toml\n"), std::string::npos);
  EXPECT_FALSE(std::regex_search(unit, std::regex("@[A-Z_]+@"))) << "an unsubstituted @VAR@";
}

TEST(SystemdUnit, PassesSystemdAnalyzeVerify) {
  if (!HaveSystemdAnalyze()) GTEST_SKIP() << "systemd-analyze not installed";
  const fs::path dir = testing::TempDir("unit_verify");
  const std::string unit = ReadText(kConfiguredUnit);
  EXPECT_TRUE(VerifyClean(VerifiableCopy(dir, unit, ExistingBinary())));

  // The check catches what it is for: a mistyped value, an unknown
  // directive, and an ExecStart that is not executable.
  const fs::path typo_dir = testing::TempDir("unit_verify_typo");
  EXPECT_FALSE(VerifyClean(VerifiableCopy(
      typo_dir, std::regex_replace(unit, std::regex("ProtectSystem=strict"), "ProtectSystem=stric"), ExistingBinary())));
  EXPECT_FALSE(VerifyClean(VerifiableCopy(
      typo_dir, std::regex_replace(unit, std::regex("LockPersonality="), "LockPersonalty="), ExistingBinary())));
  const fs::path not_executable = typo_dir / "combwatchd-not-executable";
  WriteText(not_executable, "#!/bin/sh\n");
  ::chmod(not_executable.c_str(), 0644);
  EXPECT_FALSE(VerifyClean(VerifiableCopy(typo_dir, unit, not_executable)));
}

TEST(SystemdUnit, SecurityExposureIsAtMost2_5) {
  if (!HaveSystemdAnalyze()) GTEST_SKIP() << "systemd-analyze not installed";
  const fs::path dir = testing::TempDir("unit_security");
  std::string output;
  const std::optional<double> exposure = Exposure(VerifiableCopy(dir, ReadText(kConfiguredUnit), ExistingBinary()), &output);
  ASSERT_TRUE(exposure.has_value()) << output;
  std::printf("systemd-analyze security --offline=true: overall exposure %.1f\n", *exposure);
  EXPECT_LE(*exposure, kMaxExposure) << output;

  // The same parse on an unhardened unit gives a high score: the figure above is read, not assumed.
  const fs::path bare = dir / "bare.service";
  WriteText(bare, "[Service]\nExecStart=/bin/true\n");
  const std::optional<double> bare_exposure = Exposure(bare, &output);
  ASSERT_TRUE(bare_exposure.has_value()) << output;
  EXPECT_GT(*bare_exposure, 9.0);
}

TEST(CmakeInstall, PutsEveryFileInPlaceAndKeepsAnEditedConfig) {
  const fs::path root = testing::TempDir("install_root");
  const std::string install = "DESTDIR=" + Quote(root.string()) + " " + Quote(COMBWATCH_CMAKE_COMMAND) +
                              " --install " + Quote(COMBWATCH_BINARY_DIR) + " --component systemd";
  CommandResult r = RunShell(install);
  ASSERT_EQ(r.status, 0) << r.output;

  // The install prefix the build was configured with.
  const fs::path prefix = fs::path(COMBWATCH_INSTALL_FULL_BINDIR).parent_path();
  const fs::path staged = root / prefix.relative_path();
  const fs::path config_dir = root / fs::path(COMBWATCH_CONFIG_DIR).relative_path();
  for (const fs::path& p : {staged / "lib/systemd/system/combwatchd.service",
                            staged / "lib/udev/rules.d/60-combwatch-usb3vision.rules",
                            staged / "lib/udev/rules.d/60-combwatch-gpio.rules",
                            staged / "lib/sysctl.d/60-combwatch-gige.conf",
                            staged / "share/doc/combwatch/daemon.md",
                            config_dir / "combwatchd.toml", config_dir / "combwatchd.toml.example"}) {
    EXPECT_TRUE(fs::is_regular_file(p)) << p << "\n" << r.output;
  }
  EXPECT_EQ(ReadText(staged / "lib/systemd/system/combwatchd.service"), ReadText(kConfiguredUnit));

  // The installed configuration is one the daemon accepts.
  Result<daemon::DaemonConfig> loaded = daemon::LoadDaemonConfig(config_dir / "combwatchd.toml");
  EXPECT_TRUE(loaded.ok()) << loaded.error().message;

  // An operator's edit survives the next install; the example is refreshed.
  WriteText(config_dir / "combwatchd.toml", "[labels]\nrobot = \"aroba-3\"\n");
  WriteText(config_dir / "combwatchd.toml.example", "stale");
  r = RunShell(install);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(ReadText(config_dir / "combwatchd.toml"), "[labels]\nrobot = \"aroba-3\"\n");
  EXPECT_EQ(ReadText(config_dir / "combwatchd.toml.example"),
            ReadText(fs::path(COMBWATCH_SOURCE_DIR) / "systemd/combwatchd.toml"));
}

TEST(SysctlSnippet, NamesExistingKeysWithNumbers) {
  if (!fs::exists("/proc/sys/net/core")) GTEST_SKIP() << "no /proc/sys/net/core";
  std::ifstream in(fs::path(COMBWATCH_SOURCE_DIR) / "systemd/60-combwatch-gige.conf");
  int settings = 0, line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    std::smatch m;
    ASSERT_TRUE(std::regex_match(line, m, std::regex(R"(([a-z0-9_.]+) = ([0-9]+))"))) << line_no << ": " << line;
    const fs::path proc = fs::path("/proc/sys") / std::regex_replace(m[1].str(), std::regex("\\."), "/");
    EXPECT_TRUE(fs::exists(proc)) << line_no << ": " << proc;
    ++settings;
  }
  EXPECT_EQ(settings, 2);
}

TEST(UdevRules, EveryRuleIsWellFormed) {
  // udevadm verify arrived after Debian 12's systemd 252; this checks the
  // shape udev parses: comma-separated KEY[{attr}] OP "value" items, with at
  // least one match and one assignment per rule.
  const std::regex item(R"re((SUBSYSTEM|KERNEL|ENV\{[A-Z_]+\}|ATTRS?\{[a-zA-Z_]+\}|GROUP|MODE|TAG)(==|!=|=|\+=)"[^"]*")re");
  for (const char* name : {"60-combwatch-usb3vision.rules", "60-combwatch-gpio.rules"}) {
    std::ifstream in(fs::path(COMBWATCH_SOURCE_DIR) / "systemd" / name);
    int rules = 0, line_no = 0;
    for (std::string line; std::getline(in, line);) {
      ++line_no;
      if (line.empty() || line[0] == '#') continue;
      bool match = false, assign = false;
      std::stringstream items(line);
      for (std::string it; std::getline(items, it, ',');) {
        it = std::regex_replace(it, std::regex("^ +| +$"), "");
        std::smatch m;
        ASSERT_TRUE(std::regex_match(it, m, item)) << name << ":" << line_no << ": " << it;
        (m[2] == "==" || m[2] == "!=" ? match : assign) = true;
      }
      EXPECT_TRUE(match && assign) << name << ":" << line_no;
      ++rules;
    }
    EXPECT_GE(rules, 1) << name;
  }
}

}  // namespace
}  // namespace combwatch
