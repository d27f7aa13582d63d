// combwatchd's configuration: /etc/combwatch/combwatchd.toml (docs/daemon.md
// is the reference, systemd/combwatchd.toml the documented example).
//
// Every field has a default, so an empty file is a valid configuration for a
// robot with an Aravis camera and SocketCAN on can0. LoadDaemonConfig parses
// the TOML with toml++ and is strict: an unknown section or key (a typo), a
// value of the wrong type, and a value out of range are all errors, each
// naming the dotted key and the file:line:column where it was written, e.g.
//   /etc/combwatch/combwatchd.toml:12:15: camera.exposure_us: must be > 0 (got -5)
// A cross-field problem (health.success_ratio_warn below its _error level)
// names the key and line of one of the fields involved. Nothing is applied
// from a file that has any error: the caller gets every problem at once
// (for `combwatchd --check-config`) and the first as the Result's error, and
// exits with kExitConfig (78, EX_CONFIG).
//
// DaemonConfig::Problems is the one place the ranges live: IsValid, the
// loader and the docs all follow it. ReloadableSettings is the subset that a
// SIGHUP may change without a restart (health thresholds and log level);
// ReloadSettings reloads it and names the keys that changed but need a restart.
#pragma once

#include <array>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/enum_names.h"
#include "core/host_port.h"
#include "core/result.h"
#include "daemon/log/log_level.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/health/health.h"

namespace combwatch::daemon {

inline constexpr int kExitConfig = 78;  // EX_CONFIG (sysexits.h)
inline constexpr const char* kDefaultConfigPath = "/etc/combwatch/combwatchd.toml";

enum class CameraDriver { kAravis, kV4l2, kReplay };
enum class PixelFormat { kMono8, kMono16 };
enum class TriggerMode { kFreeRun, kSoftware, kLine };
enum class PositionDriver { kSocketCan, kReplay };
enum class MappingBackend { kLocal, kSlurm, kNone };

// The names used in the file ("aravis", "Mono16", "free-run", ...).
inline constexpr EnumName<CameraDriver> kCameraDriverNames[] = {
    {CameraDriver::kAravis, "aravis"}, {CameraDriver::kV4l2, "v4l2"}, {CameraDriver::kReplay, "replay"}};
constexpr std::span<const EnumName<CameraDriver>> EnumNames(CameraDriver) { return kCameraDriverNames; }
inline constexpr EnumName<PixelFormat> kPixelFormatNames[] = {{PixelFormat::kMono8, "Mono8"},
                                                              {PixelFormat::kMono16, "Mono16"}};
constexpr std::span<const EnumName<PixelFormat>> EnumNames(PixelFormat) { return kPixelFormatNames; }
inline constexpr EnumName<TriggerMode> kTriggerModeNames[] = {
    {TriggerMode::kFreeRun, "free-run"}, {TriggerMode::kSoftware, "software"}, {TriggerMode::kLine, "line"}};
constexpr std::span<const EnumName<TriggerMode>> EnumNames(TriggerMode) { return kTriggerModeNames; }
inline constexpr EnumName<PositionDriver> kPositionDriverNames[] = {{PositionDriver::kSocketCan, "socketcan"},
                                                                    {PositionDriver::kReplay, "replay"}};
constexpr std::span<const EnumName<PositionDriver>> EnumNames(PositionDriver) { return kPositionDriverNames; }
inline constexpr EnumName<MappingBackend> kMappingBackendNames[] = {
    {MappingBackend::kLocal, "local"}, {MappingBackend::kSlurm, "slurm"}, {MappingBackend::kNone, "none"}};
constexpr std::span<const EnumName<MappingBackend>> EnumNames(MappingBackend) { return kMappingBackendNames; }
inline const char* CameraDriverName(CameraDriver v) { return NameOf(v); }
inline const char* PixelFormatName(PixelFormat v) { return NameOf(v); }
inline const char* TriggerModeName(TriggerMode v) { return NameOf(v); }
inline const char* PositionDriverName(PositionDriver v) { return NameOf(v); }
inline const char* MappingBackendName(MappingBackend v) { return NameOf(v); }

struct DaemonSection {
  std::string state_dir = "/var/lib/combwatch";  // StateDirectory=combwatch; scans/, history.db
  LogLevel log_level = LogLevel::kInfo;
};

// Metric labels; empty: the scan's own (scan.json, ScanControl), else these.
struct LabelsSection {
  std::string robot;
  std::string side;
};

struct SensorRegion {
  int x = 0, y = 0;
  int width = 0, height = 0;  // 0: the full sensor (then x and y must be 0)
};

struct CameraSection {
  CameraDriver driver = CameraDriver::kAravis;
  std::string device_id;      // aravis: arv device id ("Vendor-Model-Serial" or IP); empty = the first camera
  PixelFormat pixel_format = PixelFormat::kMono8;
  SensorRegion region;
  double exposure_us = 5000;
  double gain_db = 0;
  TriggerMode trigger = TriggerMode::kFreeRun;
  int packet_size = 0;              // GigE Vision packet size, bytes; 0 = negotiate with the camera
  int socket_buffer_bytes = 0;      // GigE stream socket buffer; 0 = Aravis's automatic size
  int frame_timeout_ms = 2000;      // silent this long while the gantry moves along a row: stalled, reopened (frame_stall.h)
  std::string v4l2_device = "/dev/video0";
  std::string v4l2_format = "GREY";  // fourcc: GREY (8-bit) or Y16 (16-bit)
};

struct PositionsSection {
  PositionDriver driver = PositionDriver::kSocketCan;
  std::string interface = "can0";
  std::string dbc_file;            // empty: the default 0x310 layout of the scan format
  uint32_t position_id = 0x310;    // without a DBC: the position report's CAN id
  uint32_t control_id = 0x311;     // without a DBC: the ScanControl message's CAN id
  double rate_hz = 50;             // expected position report rate (staleness: 10 periods without one)
};

// GPIO is optional: with chip empty, or neither line set, there is none.
struct GpioSection {
  std::string chip;                     // "gpiochip0" or "/dev/gpiochip0"
  std::optional<int> scan_active_line;  // input: high (or low with active_low) while the gantry scans
  bool active_low = false;
  std::optional<int> fault_line;        // output: driven while any component's health is ERROR
};

struct ReplaySection {
  std::vector<std::string> scans;  // scan directories, one scan each, in order
  double speed = 0;                // 0: as fast as possible; else recorded time x speed
};

struct ScanSection {
  double inactivity_timeout_s = 30;  // a scan with no frame for this long ends (no stop seen)
  // A jump of the host clock larger than this, seen against the monotonic
  // clock, is removed from the scan's timestamps (ClockStepFilter); 0 = off.
  double clock_step_threshold_ms = 250;
  double pixel_size_um = 40;
  // Gantry mm to world px, row-major 2x2; empty: diag(1000 / pixel_size_um).
  std::optional<std::array<double, 4>> mm_to_px;
  int image_width = 1920, image_height = 1080;
};

// The registration knobs worth exposing; everything else keeps the
// DiagnoseOptions defaults (the same numbers `combwatch diagnose` uses).
struct DiagnosticsSection {
  int threads = 0;               // registration workers; 0 = all cores
  int queue_frames = 16;         // frames queued for the recorder (each holds its image: 16 x 1920x1080 = 33 MB + heatmaps); live sources drop beyond it (counted)
  int neighbours = 2;
  bool require_consistency = true;
  double consistency_px = 1.0;
  double visible_occlusion = 0.6;
  double row_change_fraction = 0.3;
  HeatmapSource heatmaps = HeatmapSource::kAuto;
  std::string onnx_model;        // needed when heatmaps = "onnx"
  WeightScheme weights = WeightScheme::kNone;
  bool robust = true;            // the KLT's model-free bee rejection
  bool translation_first = true; // KltOptions::translation_first (false: the reference's affine fit)
  int klt_levels = 1;
  int max_iterations = 50;
  double min_unchanged_share = 0.15;

  DiagnoseOptions ToDiagnoseOptions() const;
};

struct MetricsSection {
  std::string bind = "127.0.0.1:9464";  // host:port of the Prometheus exporter
};

// [health]: the levels of the health rules, one type from this file to the
// exported verdicts and the alert rules (diagnostics/health/health.h); its
// field names are the keys.
using HealthThresholds = combwatch::HealthThresholds;

struct RetentionSection {
  int keep_scans = 20;   // keep at most this many recorded scans (0 = no count limit)
  double max_gb = 50;    // and at most this much spool (0 = no size limit); pending jobs are never removed
};

struct MappingSection {
  MappingBackend backend = MappingBackend::kLocal;
  std::string command;               // empty: the `combwatch` installed next to combwatchd
  std::vector<std::string> extra_args;  // appended to `combwatch map SCAN ...`
  int nice = 19;                     // 0..19: the mapping worker's nice level
  // after each map (either backend; slurm: on this machine once the map is
  // committed), fuse the newest N maps of the robot and side into
  // maps/fused-ROBOT-SIDE (`combwatch fuse`, the new map the reference);
  // 0 = off, else 2..50.
  int fuse_last = 0;
  // backend = "slurm" (docs/slurm.md): `combwatch map SCAN --out DIR --backend slurm ...`
  std::string partition;             // empty: the cluster's default partition
  int chunk = 64;                    // candidate pairs per array task
  int cpus_per_task = 1;             // registration threads per array task
  std::vector<std::string> sbatch_args;  // extra sbatch arguments (--account=..., --mem=...)
  double poll_seconds = 10;          // how often running jobs are looked at (squeue)
  double submit_retry_seconds = 30;  // first wait after a failed submission; doubles up to 32x
};

struct ConfigProblem {
  std::string key;      // dotted key ("camera.exposure_us"), or the section for an unknown key's parent
  std::string message;  // what is wrong, e.g. "must be > 0 (got -5)"
};

struct DaemonConfig {
  DaemonSection daemon;
  LabelsSection labels;
  CameraSection camera;
  PositionsSection positions;
  GpioSection gpio;
  ReplaySection replay;
  ScanSection scan;
  DiagnosticsSection diagnostics;
  MetricsSection metrics;
  HealthThresholds health;
  RetentionSection retention;
  MappingSection mapping;

  // Every range and cross-field problem, keyed by dotted key; empty = valid.
  std::vector<ConfigProblem> Problems() const;
  bool IsValid(std::string* error) const;  // the first problem as "key: message"
};

// Parses TOML text; `source` names it in errors (a path or "<string>").
// On failure the error is the first problem; *all_problems (optional) gets
// every one, each a full "source:line:column: key: message" line.
Result<DaemonConfig> ParseDaemonConfig(std::string_view text, const std::string& source,
                                       std::vector<std::string>* all_problems = nullptr);
// Reads and parses a file (an unreadable file is an error naming it).
Result<DaemonConfig> LoadDaemonConfig(const std::filesystem::path& path,
                                      std::vector<std::string>* all_problems = nullptr);


// What a SIGHUP may change without a restart.
struct ReloadableSettings {
  LogLevel log_level = LogLevel::kInfo;
  HealthThresholds health;

  static ReloadableSettings From(const DaemonConfig& config);
};

struct Reload {
  ReloadableSettings settings;
  DaemonConfig config;                        // the whole new file, as loaded
  std::vector<std::string> restart_required;  // dotted keys that differ from `running` outside the reloadable subset
};

// Loads `path` again. `running` is the configuration as loaded from the file
// at start, before command-line overrides (--log-level, --state-dir, ...),
// so that an override does not show up as a change. On any error the running settings stay as they are
// (the caller logs the error and keeps going); otherwise the caller applies
// `settings` and warns about `restart_required`.
Result<Reload> ReloadSettings(const std::filesystem::path& path, const DaemonConfig& running);

// Every key of the file with its value in TOML syntax, in file order
// ("camera.exposure_us", "5000.0"); unset optionals are left out. The
// reference for docs and for DifferingKeys.
std::vector<std::pair<std::string, std::string>> FlattenConfig(const DaemonConfig& config);
// Every key the file may contain, in file order.
std::vector<std::string> ConfigKeys();

// Dotted keys whose values differ between a and b.
std::vector<std::string> DifferingKeys(const DaemonConfig& a, const DaemonConfig& b);

}  // namespace combwatch::daemon
