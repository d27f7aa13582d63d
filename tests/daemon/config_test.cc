#include "daemon/config/config.h"

#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include <gtest/gtest.h>

#include "tests/tests_common.h"

namespace combwatch::daemon {
namespace {

namespace fs = std::filesystem;

const fs::path kExample = fs::path(COMBWATCH_SOURCE_DIR) / "systemd/combwatchd.toml";

std::string ReadText(const fs::path& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The one error of `text`, asserting there is exactly one.
std::string OnlyError(const std::string& text) {
  std::vector<std::string> all;
  Result<DaemonConfig> r = ParseDaemonConfig(text, "test.toml", &all);
  EXPECT_FALSE(r.ok()) << text;
  if (r.ok()) return "";
  EXPECT_EQ(all.size(), 1u) << ::testing::PrintToString(all);
  EXPECT_EQ(all.front(), r.error().message);
  return r.error().message;
}

TEST(DaemonConfig, DefaultsAreValidAndAnEmptyFileGivesThem) {
  DaemonConfig defaults;
  std::string why;
  EXPECT_TRUE(defaults.IsValid(&why)) << why;
  Result<DaemonConfig> r = ParseDaemonConfig("", "empty.toml");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(DifferingKeys(*r, defaults).empty());
}

TEST(DaemonConfig, TheShippedExampleLoadsCleanWithTheDefaults) {
  std::vector<std::string> all;
  Result<DaemonConfig> r = LoadDaemonConfig(kExample, &all);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(all.empty());
  // The example documents the defaults: loading it changes nothing.
  EXPECT_EQ(DifferingKeys(*r, DaemonConfig{}), std::vector<std::string>{});
}

TEST(DaemonConfig, TheExampleAndTheDocsNameEveryKey) {
  const std::string example = ReadText(kExample);
  const std::string docs = ReadText(fs::path(COMBWATCH_SOURCE_DIR) / "docs/daemon.md");
  ASSERT_FALSE(docs.empty());
  for (const std::string& key : ConfigKeys()) {
    const std::string section = key.substr(0, key.find('.'));
    const std::string name = key.substr(key.find('.') + 1);
    // In the example: in its section, set or commented out ("# fault_line = 27").
    const size_t begin = example.find("\n[" + section + "]\n");
    ASSERT_NE(begin, std::string::npos) << section;
    const size_t end = example.find("\n[", begin + 1);
    const std::string body = example.substr(begin, end == std::string::npos ? std::string::npos : end - begin);
    EXPECT_TRUE(std::regex_search(body, std::regex("(^|\n)(# )?" + name + " = "))) << key << " missing in the example";
    EXPECT_NE(docs.find("`" + key + "`"), std::string::npos) << key << " missing in docs/daemon.md";
  }
}

TEST(DaemonConfig, EveryFieldReadsBackWhatItPrints) {
  // Non-default values everywhere, printed as TOML by FlattenConfig, parsed
  // again: any field whose reader and printer disagree shows up as a difference.
  DaemonConfig c;
  c.daemon.state_dir = "/srv/combwatch";
  c.daemon.log_level = LogLevel::kDebug;
  c.labels.robot = "aroba \"2\"";
  c.labels.side = "B";
  c.camera.driver = CameraDriver::kV4l2;
  c.camera.device_id = "Basler-acA1920-123";
  c.camera.pixel_format = PixelFormat::kMono16;
  c.camera.region = {8, 4, 1280, 720};
  c.camera.exposure_us = 1234.5;
  c.camera.gain_db = 3;
  c.camera.trigger = TriggerMode::kLine;
  c.camera.packet_size = 8192;
  c.camera.socket_buffer_bytes = 1 << 24;
  c.camera.frame_timeout_ms = 500;
  c.camera.v4l2_device = "/dev/video2";
  c.camera.v4l2_format = "Y16";
  c.positions.interface = "can1";
  c.positions.dbc_file = "/etc/combwatch/gantry.dbc";
  c.positions.position_id = 0x123;
  c.positions.control_id = 0x1ABCDEF0;
  c.positions.rate_hz = 200;
  c.gpio.chip = "gpiochip1";
  c.gpio.scan_active_line = 5;
  c.gpio.active_low = true;
  c.gpio.fault_line = 6;
  c.replay.scans = {"/a", "/b c"};
  c.replay.speed = 2.5;
  c.scan.inactivity_timeout_s = 12;
  c.scan.clock_step_threshold_ms = 500;
  c.scan.pixel_size_um = 33.3;
  c.scan.mm_to_px = std::array<double, 4>{30, 0.5, -0.25, -30};
  c.scan.image_width = 1280;
  c.scan.image_height = 720;
  c.diagnostics.threads = 3;
  c.diagnostics.queue_frames = 99;
  c.diagnostics.neighbours = 3;
  c.diagnostics.require_consistency = false;
  c.diagnostics.consistency_px = 0.75;
  c.diagnostics.visible_occlusion = 0.5;
  c.diagnostics.row_change_fraction = 0.4;
  c.diagnostics.heatmaps = HeatmapSource::kOnnx;
  c.diagnostics.onnx_model = "/models/bees.onnx";
  c.diagnostics.weights = WeightScheme::kDistance;
  c.diagnostics.robust = false;
  c.diagnostics.translation_first = false;
  c.diagnostics.klt_levels = 2;
  c.diagnostics.max_iterations = 80;
  c.diagnostics.min_unchanged_share = 0.2;
  c.metrics.bind = "[::1]:9500";
  c.health.success_ratio_warn = 0.9;
  c.health.success_ratio_error = 0.6;
  c.health.success_drop_warn = 0.25;
  c.health.success_drop_window_hours = 24;
  c.health.drift_px_per_step_warn = 0.4;
  c.health.drift_px_per_step_error = 1.2;
  c.health.correction_px_warn = 1.5;
  c.health.correction_px_error = 4;
  c.health.affine_deviation_warn = 0.02;
  c.health.affine_deviation_error = 0.05;
  c.health.seconds_without_scan_warn = 3600;
  c.health.seconds_without_scan_error = 7200;
  c.health.driver_down_seconds = 12;
  c.health.min_pairs = 4;
  c.health.storage_free_gb_warn = 2.5;
  c.health.storage_free_gb_error = 0.5;
  c.health.mapping_queue_warn = 9;
  c.retention = {5, 1.5};
  c.mapping.backend = MappingBackend::kSlurm;
  c.mapping.partition = "mapping";
  c.mapping.chunk = 200;
  c.mapping.cpus_per_task = 4;
  c.mapping.sbatch_args = {"--account=bees", "--mem=4G"};
  c.mapping.poll_seconds = 2.5;
  c.mapping.submit_retry_seconds = 5;
  c.mapping.command = "/opt/combwatch/bin/combwatch";
  c.mapping.extra_args = {"--threads", "1"};
  c.mapping.nice = 10;
  c.mapping.fuse_last = 3;
  std::string why;
  ASSERT_TRUE(c.IsValid(&why)) << why;

  // The replay drivers go together, so they get a variant of their own.
  DaemonConfig replay = c;
  replay.camera.driver = CameraDriver::kReplay;
  replay.positions.driver = PositionDriver::kReplay;
  ASSERT_TRUE(replay.IsValid(&why)) << why;

  std::set<std::string> changed;
  for (const DaemonConfig* config : {&c, &replay}) {
    std::string text, section;
    for (const auto& [key, value] : FlattenConfig(*config)) {
      const std::string s = key.substr(0, key.find('.'));
      if (s != section) text += "[" + (section = s) + "]\n";
      text += key.substr(key.find('.') + 1) + " = " + value + "\n";
    }
    Result<DaemonConfig> back = ParseDaemonConfig(text, "flat.toml");
    ASSERT_TRUE(back.ok()) << back.error().message << "\n" << text;
    EXPECT_EQ(DifferingKeys(*config, *back), std::vector<std::string>{}) << text;
    for (const std::string& key : DifferingKeys(*config, DaemonConfig{})) changed.insert(key);
  }
  for (const std::string& key : ConfigKeys()) EXPECT_EQ(changed.count(key), 1u) << key << ": the test must change it";
}

TEST(DaemonConfig, AnUnknownKeyNamesItsLineAndTheLikelyKey) {
  const std::string e = OnlyError("[camera]\nexposure_us = 100\nexposre_us = 200\n");
  EXPECT_EQ(e, "test.toml:3:1: camera.exposre_us: unknown key (did you mean camera.exposure_us?)");
}

TEST(DaemonConfig, AKeyInTheWrongSectionSaysWhereItBelongs) {
  const std::string e = OnlyError("[daemon]\n\nbind = \"0.0.0.0:1\"\n");
  EXPECT_EQ(e, "test.toml:3:1: daemon.bind: unknown key (it belongs in [metrics]: metrics.bind)");
}

TEST(DaemonConfig, AnUnknownSectionIsAnError) {
  const std::string e = OnlyError("[camra]\ndriver = \"v4l2\"\n");
  EXPECT_EQ(e.rfind("test.toml:1:2: camra: unknown section (did you mean [camera]?)", 0), 0u) << e;
  const std::string top = OnlyError("log_level = \"info\"\n");
  EXPECT_EQ(top.rfind("test.toml:1:1: log_level: unknown key", 0), 0u) << top;
}

TEST(DaemonConfig, AWrongTypeNamesKeyLineAndColumn) {
  EXPECT_EQ(OnlyError("[camera]\nexposure_us = \"fast\"\n"),
            "test.toml:2:15: camera.exposure_us: expected a number, got a string");
  EXPECT_EQ(OnlyError("[diagnostics]\nthreads = 2.5\n"), "test.toml:2:11: diagnostics.threads: expected an integer, got a float");
  EXPECT_EQ(OnlyError("[gpio]\nactive_low = 1\n"), "test.toml:2:14: gpio.active_low: expected true or false, got an integer");
  EXPECT_EQ(OnlyError("[replay]\nscans = [\"a\", 3]\n"),
            "test.toml:2:9: replay.scans: expected an array of strings, got an array element");
  EXPECT_EQ(OnlyError("[camera]\nregion = [0, 0, 640]\n"),
            "test.toml:2:10: camera.region: expected [x, y, width, height] integers, got 3 elements");
  EXPECT_EQ(OnlyError("[camera]\n  trigger = \"hardware\"\n"),
            "test.toml:2:13: camera.trigger: must be one of free-run | software | line (got \"hardware\")");
  EXPECT_EQ(OnlyError("camera = 3\n"), "test.toml:1:10: camera: expected a section [camera], got an integer");
}

TEST(DaemonConfig, OutOfRangeValuesNameKeyAndLine) {
  EXPECT_EQ(OnlyError("[camera]\nexposure_us = -5\n"),
            "test.toml:2:15: camera.exposure_us: must be > 0 and <= 10000000 (10 s) (got -5.0)");
  EXPECT_EQ(OnlyError("[mapping]\nnice = 20\n"), "test.toml:2:8: mapping.nice: must be in 0..19 (got 20)");
  EXPECT_EQ(OnlyError("[mapping]\nfuse_last = 1\n"),
            "test.toml:2:13: mapping.fuse_last: must be 0 (off) or in 2..50 (got 1)");
  EXPECT_EQ(OnlyError("[positions]\nposition_id = 0x20000000\n"),
            "test.toml:2:15: positions.position_id: must be a CAN id in 0..0x1FFFFFFF (got 536870912)");
  EXPECT_EQ(OnlyError("[metrics]\nbind = \"localhost\"\n"),
            "test.toml:2:8: metrics.bind: must be host:port (got \"localhost\")");
  EXPECT_EQ(OnlyError("[daemon]\nstate_dir = \"spool\"\n"),
            "test.toml:2:13: daemon.state_dir: must be an absolute path (got \"spool\")");
  EXPECT_EQ(OnlyError("[scan]\nmm_to_px = [[1.0, 2.0], [2.0, 4.0]]\n"),
            "test.toml:2:12: scan.mm_to_px: must be finite and invertible");
  EXPECT_EQ(OnlyError("[scan]\nclock_step_threshold_ms = 5\n"),
            "test.toml:2:27: scan.clock_step_threshold_ms: must be 0 (off) or in [10, 3600000] (got 5.0)");
}

TEST(DaemonConfig, RegistrationRangesComeFromDiagnoseOptions) {
  // The same ranges as `combwatch diagnose`, reported under the config's key.
  EXPECT_EQ(OnlyError("[diagnostics]\nklt_levels = 9\n"),
            "test.toml:2:14: diagnostics.klt_levels: klt: levels must be in 1..8");
  EXPECT_EQ(OnlyError("[diagnostics]\nneighbours = 0\n"),
            "test.toml:2:14: diagnostics.neighbours: neighbours must be in 1..8");
  EXPECT_EQ(OnlyError("[diagnostics]\nheatmaps = \"onnx\"\n"),
            "test.toml: diagnostics.onnx_model: must name an .onnx file when diagnostics.heatmaps = \"onnx\"");
  DiagnosticsSection d;
  d.neighbours = 3;
  d.klt_levels = 4;
  d.robust = false;
  d.translation_first = false;
  d.weights = WeightScheme::kBinary;
  const DiagnoseOptions o = d.ToDiagnoseOptions();
  EXPECT_EQ(o.neighbours, 3);
  EXPECT_EQ(o.klt.levels, 4);
  EXPECT_GE(o.preprocess.levels, 4);
  EXPECT_FALSE(o.klt.robust);
  EXPECT_FALSE(o.klt.translation_first);
  EXPECT_EQ(o.weights.scheme, WeightScheme::kBinary);
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
}

TEST(DaemonConfig, DiagnosticsDefaultsAreThoseOfCombwatchDiagnose) {
  // The daemon and `combwatch diagnose` must compute the same numbers on a
  // scan unless the operator changes a knob.
  const DiagnoseOptions daemon = DiagnosticsSection{}.ToDiagnoseOptions();
  const DiagnoseOptions cli;
  EXPECT_EQ(daemon.threads, cli.threads);
  EXPECT_EQ(daemon.neighbours, cli.neighbours);
  EXPECT_EQ(daemon.require_consistency, cli.require_consistency);
  EXPECT_EQ(daemon.consistency_px, cli.consistency_px);
  EXPECT_EQ(daemon.visible_occlusion, cli.visible_occlusion);
  EXPECT_EQ(daemon.row_change_fraction, cli.row_change_fraction);
  EXPECT_EQ(daemon.heatmaps, cli.heatmaps);
  EXPECT_EQ(daemon.weights.scheme, cli.weights.scheme);
  EXPECT_EQ(daemon.klt.robust, cli.klt.robust);
  EXPECT_EQ(daemon.klt.translation_first, cli.klt.translation_first);
  EXPECT_EQ(daemon.klt.levels, cli.klt.levels);
  EXPECT_EQ(daemon.klt.max_iterations, cli.klt.max_iterations);
  EXPECT_EQ(daemon.klt.min_unchanged_share, cli.klt.min_unchanged_share);
  EXPECT_EQ(daemon.preprocess.levels, cli.preprocess.levels);
}

TEST(DaemonConfig, CrossFieldProblemsPointAtAKeyThatWasWritten) {
  EXPECT_EQ(OnlyError("[health]\nsuccess_ratio_warn = 0.7\nsuccess_ratio_error = 0.75\n"),
            "test.toml:3:23: health.success_ratio_error: must be <= health.success_ratio_warn (0.7): a ratio is worse "
            "when lower (got 0.75)");
  EXPECT_EQ(OnlyError("[health]\ndrift_px_per_step_error = 0.1\n"),
            "test.toml:2:27: health.drift_px_per_step_error: must be >= health.drift_px_per_step_warn (0.5) (got 0.1)");
  EXPECT_EQ(OnlyError("[health]\nstorage_free_gb_error = 30.0\n"),
            "test.toml:2:25: health.storage_free_gb_error: must be <= health.storage_free_gb_warn (20): free space "
            "is worse when lower (got 30)");
  EXPECT_EQ(OnlyError("[health]\nstorage_free_gb_error = -2.0\n"),
            "test.toml:2:25: health.storage_free_gb_error: must be >= 0 (got -2)");
  EXPECT_EQ(OnlyError("[gpio]\nfault_line = 4\n"), "test.toml:2:14: gpio.fault_line: needs gpio.chip");
  // The key involved was not written: the file alone is named.
  EXPECT_EQ(OnlyError("[camera]\ndriver = \"replay\"\n[replay]\nscans = [\"/s\"]\n"),
            "test.toml: positions.driver: a replayed camera needs the replayed positions: camera.driver is "
            "\"replay\", positions.driver is \"socketcan\"");
  // A live camera with recorded gantry motion needs a pace.
  EXPECT_EQ(OnlyError("[positions]\ndriver = \"replay\"\n[replay]\nscans = [\"/s\"]\n"),
            "test.toml: replay.speed: must be > 0 when a live camera (camera.driver \"aravis\") takes its positions "
            "from the replay (got 0.0)");
  EXPECT_EQ(OnlyError("[camera]\ndriver = \"v4l2\"\nv4l2_format = \"Y16\"\n"),
            "test.toml: camera.pixel_format: must be Mono16 with v4l2_format = \"Y16\" (got \"Mono8\")");
}

TEST(DaemonConfig, EveryProblemIsReportedAndNothingIsApplied) {
  std::vector<std::string> all;
  Result<DaemonConfig> r = ParseDaemonConfig(
      "[camera]\ngain_db = 99\nbogus = 1\n[retention]\nkeep_scans = -1\n[mapping]\nbackend = \"pbs\"\n", "x.toml", &all);
  ASSERT_FALSE(r.ok());
  ASSERT_EQ(all.size(), 4u) << ::testing::PrintToString(all);
  // In file order, whatever kind of problem.
  EXPECT_EQ(all[0], "x.toml:2:11: camera.gain_db: must be in [0, 60] (got 99.0)");
  EXPECT_EQ(all[1], "x.toml:3:1: camera.bogus: unknown key");
  EXPECT_EQ(all[2], "x.toml:5:14: retention.keep_scans: must be >= 0 (0 = no count limit) (got -1)");
  EXPECT_EQ(all[3], "x.toml:7:11: mapping.backend: must be one of local | slurm | none (got \"pbs\")");
  EXPECT_EQ(r.error().message, all[0]);
}

TEST(DaemonConfig, SyntaxErrorsNameLineAndColumn) {
  const std::string e = OnlyError("[daemon]\nlog_level = \"info\nstate_dir = \"/x\"\n");
  EXPECT_EQ(e.rfind("test.toml:2:", 0), 0u) << e;
  const std::string dup = OnlyError("[camera]\ngain_db = 1\ngain_db = 2\n");
  EXPECT_EQ(dup.rfind("test.toml:3:", 0), 0u) << dup;
}

TEST(DaemonConfig, AMissingFileIsNamed) {
  std::vector<std::string> all;
  Result<DaemonConfig> r = LoadDaemonConfig("/nonexistent/combwatchd.toml", &all);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message,
            "/nonexistent/combwatchd.toml: cannot open the configuration file: No such file or directory");
  EXPECT_EQ(all, std::vector<std::string>{r.error().message});
  const fs::path dir = testing::TempDir("config_dir");
  Result<DaemonConfig> d = LoadDaemonConfig(dir);
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.error().message, dir.string() + ": is a directory, not a configuration file");
}

TEST(DaemonConfig, LogLevelAcceptsWarningAndRejectsOthers) {
  Result<DaemonConfig> r = ParseDaemonConfig("[daemon]\nlog_level = \"warning\"\n", "t");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->daemon.log_level, LogLevel::kWarn);
  EXPECT_EQ(OnlyError("[daemon]\nlog_level = \"verbose\"\n"),
            "test.toml:2:13: daemon.log_level: must be one of error | warn | info | debug (got \"verbose\")");
}

TEST(ReloadSettings, AppliesThresholdsAndLogLevelAndNamesTheRest) {
  const fs::path dir = testing::TempDir("reload");
  const fs::path file = dir / "combwatchd.toml";
  std::ofstream(file) << "[daemon]\nlog_level = \"info\"\n";
  Result<DaemonConfig> running = LoadDaemonConfig(file);
  ASSERT_TRUE(running.ok());

  std::ofstream(file) << "[daemon]\nlog_level = \"debug\"\n[health]\nsuccess_ratio_warn = 0.9\n"
                         "[camera]\nexposure_us = 800\n[metrics]\nbind = \"127.0.0.1:9999\"\n";
  Result<Reload> reload = ReloadSettings(file, *running);
  ASSERT_TRUE(reload.ok()) << reload.error().message;
  EXPECT_EQ(reload->settings.log_level, LogLevel::kDebug);
  EXPECT_DOUBLE_EQ(reload->settings.health.success_ratio_warn, 0.9);
  EXPECT_DOUBLE_EQ(reload->settings.health.success_ratio_error, 0.5);
  EXPECT_EQ(reload->restart_required, (std::vector<std::string>{"camera.exposure_us", "metrics.bind"}));

  // A broken edit leaves the running settings alone and says why.
  std::ofstream(file) << "[health]\nsuccess_ratio_warn = 2\n";
  Result<Reload> bad = ReloadSettings(file, *running);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message, file.string() + ":2:22: health.success_ratio_warn: must be in [0, 1] (got 2)");
}

}  // namespace
}  // namespace combwatch::daemon
