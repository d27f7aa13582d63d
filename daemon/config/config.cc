#include "daemon/config/config.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>
#include <cstring>

#include <toml++/toml.h>

namespace combwatch::daemon {

// ---- enum names ---------------------------------------------------------------------------------


// ---- value conversion: one reader and one printer per C++ type -------------------------------------

namespace {

const char* TomlTypeName(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a float";
    case toml::node_type::boolean: return "a boolean";
    case toml::node_type::date: return "a date";
    case toml::node_type::time: return "a time";
    case toml::node_type::date_time: return "a date-time";
    default: return "nothing";
  }
}

std::string Expected(const char* what, const toml::node& node) {
  return std::string("expected ") + what + ", got " + TomlTypeName(node);
}

std::string ShowDouble(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[64];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  std::string s(buf, end);
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

std::string ShowString(const std::string& v) {
  std::string out = "\"";
  for (char c : v) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      default: out += c;
    }
  }
  return out + "\"";
}

// Read: nullopt on success, else the type error. Show: TOML text, nullopt = unset.
template <typename T, typename = void>
struct Value;

template <>
struct Value<bool> {
  static std::optional<std::string> Read(const toml::node& n, bool* v) {
    if (!n.is_boolean()) return Expected("true or false", n);
    *v = n.as_boolean()->get();
    return std::nullopt;
  }
  static std::optional<std::string> Show(const bool& v) { return v ? "true" : "false"; }
};

template <>
struct Value<int> {
  static std::optional<std::string> Read(const toml::node& n, int* v) {
    if (!n.is_integer()) return Expected("an integer", n);
    const int64_t x = n.as_integer()->get();
    if (x < INT32_MIN || x > INT32_MAX) return "integer out of range (got " + std::to_string(x) + ")";
    *v = static_cast<int>(x);
    return std::nullopt;
  }
  static std::optional<std::string> Show(const int& v) { return std::to_string(v); }
};

// CAN identifiers: an integer (hex in the file reads best: 0x310).
template <>
struct Value<uint32_t> {
  static std::optional<std::string> Read(const toml::node& n, uint32_t* v) {
    if (!n.is_integer()) return Expected("an integer", n);
    const int64_t x = n.as_integer()->get();
    if (x < 0 || x > 0x1FFFFFFF) return "must be a CAN id in 0..0x1FFFFFFF (got " + std::to_string(x) + ")";
    *v = static_cast<uint32_t>(x);
    return std::nullopt;
  }
  static std::optional<std::string> Show(const uint32_t& v) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "0x%X", v);
    return std::string(buf);
  }
};

template <>
struct Value<double> {
  static std::optional<std::string> Read(const toml::node& n, double* v) {
    if (n.is_floating_point()) *v = n.as_floating_point()->get();
    else if (n.is_integer()) *v = static_cast<double>(n.as_integer()->get());
    else return Expected("a number", n);
    return std::nullopt;
  }
  static std::optional<std::string> Show(const double& v) { return ShowDouble(v); }
};

template <>
struct Value<std::string> {
  static std::optional<std::string> Read(const toml::node& n, std::string* v) {
    if (!n.is_string()) return Expected("a string", n);
    *v = n.as_string()->get();
    return std::nullopt;
  }
  static std::optional<std::string> Show(const std::string& v) { return ShowString(v); }
};

template <>
struct Value<std::vector<std::string>> {
  static std::optional<std::string> Read(const toml::node& n, std::vector<std::string>* v) {
    if (!n.is_array()) return Expected("an array of strings", n);
    std::vector<std::string> out;
    for (const toml::node& e : *n.as_array()) {
      if (!e.is_string()) return Expected("an array of strings", n) + " element";
      out.push_back(e.as_string()->get());
    }
    *v = std::move(out);
    return std::nullopt;
  }
  static std::optional<std::string> Show(const std::vector<std::string>& v) {
    std::string s = "[";
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + ShowString(v[i]);
    return s + "]";
  }
};

template <>
struct Value<std::optional<int>> {
  static std::optional<std::string> Read(const toml::node& n, std::optional<int>* v) {
    int x = 0;
    if (auto e = Value<int>::Read(n, &x)) return e;
    *v = x;
    return std::nullopt;
  }
  static std::optional<std::string> Show(const std::optional<int>& v) {
    if (!v) return std::nullopt;
    return std::to_string(*v);
  }
};

// Fixed-size numeric arrays: read from a flat TOML array of N numbers.
template <typename T, size_t N>
std::optional<std::string> ReadNumbers(const toml::node& n, std::array<T, N>* out, const char* what) {
  const toml::array* a = n.as_array();
  if (a == nullptr || a->size() != N) {
    return std::string("expected ") + what + (a ? ", got " + std::to_string(a->size()) + " elements" : ", got " + std::string(TomlTypeName(n)));
  }
  for (size_t i = 0; i < N; ++i) {
    if (auto e = Value<T>::Read((*a)[i], &(*out)[i])) return std::string("expected ") + what + " (element " + std::to_string(i) + ": " + *e + ")";
  }
  return std::nullopt;
}

template <typename T, size_t N>
std::string ShowNumbers(const std::array<T, N>& v) {
  std::string s = "[";
  for (size_t i = 0; i < N; ++i) s += (i ? ", " : "") + *Value<T>::Show(v[i]);
  return s + "]";
}

// mm_to_px: [[a, b], [c, d]] as in scan.json.
template <>
struct Value<std::optional<std::array<double, 4>>> {
  static std::optional<std::string> Read(const toml::node& n, std::optional<std::array<double, 4>>* v) {
    const toml::array* rows = n.as_array();
    const char* what = "a 2x2 matrix [[a, b], [c, d]]";
    if (rows == nullptr || rows->size() != 2) return std::string("expected ") + what;
    std::array<double, 4> m{};
    for (size_t r = 0; r < 2; ++r) {
      std::array<double, 2> row{};
      if (ReadNumbers((*rows)[r], &row, what)) return std::string("expected ") + what;
      m[2 * r] = row[0];
      m[2 * r + 1] = row[1];
    }
    *v = m;
    return std::nullopt;
  }
  static std::optional<std::string> Show(const std::optional<std::array<double, 4>>& v) {
    if (!v) return std::nullopt;
    const auto& m = *v;
    return "[[" + ShowDouble(m[0]) + ", " + ShowDouble(m[1]) + "], [" + ShowDouble(m[2]) + ", " + ShowDouble(m[3]) + "]]";
  }
};

template <>
struct Value<SensorRegion> {
  static std::optional<std::string> Read(const toml::node& n, SensorRegion* v) {
    std::array<int, 4> r{};
    if (auto e = ReadNumbers(n, &r, "[x, y, width, height] integers")) return e;
    *v = {r[0], r[1], r[2], r[3]};
    return std::nullopt;
  }
  static std::optional<std::string> Show(const SensorRegion& v) {
    return ShowNumbers(std::array<int, 4>{v.x, v.y, v.width, v.height});
  }
};

template <typename E>
struct Value<E, std::enable_if_t<std::is_enum_v<E>>> {
  static std::string Choices() {
    std::string s;
    for (const auto& e : EnumNames(E{})) s += std::string(s.empty() ? "" : " | ") + e.name;
    return s;
  }
  static std::optional<std::string> Read(const toml::node& n, E* v) {
    if (!n.is_string()) return Expected(("one of " + Choices()).c_str(), n);
    const std::string s = n.as_string()->get();
    if (const auto named = EnumFromName<E>(s)) {
      *v = *named;
      return std::nullopt;
    }
    if constexpr (std::is_same_v<E, LogLevel>) {
      if (ParseLogLevel(s, v)) return std::nullopt;  // "warning"
    }
    return "must be one of " + Choices() + " (got \"" + s + "\")";
  }
  static std::optional<std::string> Show(const E& v) { return ShowString(NameOf(v)); }
};

// ---- the field table: every key of the file, once ------------------------------------------------

struct Field {
  std::string key;  // "camera.exposure_us"
  std::function<std::optional<std::string>(const toml::node&, DaemonConfig&)> read;
  std::function<std::optional<std::string>(const DaemonConfig&)> show;
};

template <typename Access>
Field MakeField(std::string key, Access access) {
  using T = std::remove_reference_t<decltype(access(std::declval<DaemonConfig&>()))>;
  return Field{std::move(key),
               [access](const toml::node& n, DaemonConfig& c) { return Value<T>::Read(n, &access(c)); },
               [access](const DaemonConfig& c) { return Value<T>::Show(access(const_cast<DaemonConfig&>(c))); }};
}

#define CW_FIELD(section, member) \
  MakeField(#section "." #member, [](DaemonConfig& c) -> auto& { return c.section.member; })

const std::vector<Field>& Fields() {
  static const std::vector<Field> fields = [] {
    std::vector<Field> f = {
        CW_FIELD(daemon, state_dir),
        CW_FIELD(daemon, log_level),
        CW_FIELD(labels, robot),
        CW_FIELD(labels, side),
        CW_FIELD(camera, driver),
        CW_FIELD(camera, device_id),
        CW_FIELD(camera, pixel_format),
        CW_FIELD(camera, region),
        CW_FIELD(camera, exposure_us),
        CW_FIELD(camera, gain_db),
        CW_FIELD(camera, trigger),
        CW_FIELD(camera, packet_size),
        CW_FIELD(camera, socket_buffer_bytes),
        CW_FIELD(camera, frame_timeout_ms),
        CW_FIELD(camera, v4l2_device),
        CW_FIELD(camera, v4l2_format),
        CW_FIELD(positions, driver),
        CW_FIELD(positions, interface),
        CW_FIELD(positions, dbc_file),
        CW_FIELD(positions, position_id),
        CW_FIELD(positions, control_id),
        CW_FIELD(positions, rate_hz),
        CW_FIELD(gpio, chip),
        CW_FIELD(gpio, scan_active_line),
        CW_FIELD(gpio, active_low),
        CW_FIELD(gpio, fault_line),
        CW_FIELD(replay, scans),
        CW_FIELD(replay, speed),
        CW_FIELD(scan, inactivity_timeout_s),
        CW_FIELD(scan, clock_step_threshold_ms),
        CW_FIELD(scan, pixel_size_um),
        CW_FIELD(scan, mm_to_px),
    };
    // scan.image_size = [width, height] lives in two ints.
    f.push_back(Field{"scan.image_size",
                      [](const toml::node& n, DaemonConfig& c) -> std::optional<std::string> {
                        std::array<int, 2> wh{};
                        if (auto e = ReadNumbers(n, &wh, "[width, height] integers")) return e;
                        c.scan.image_width = wh[0];
                        c.scan.image_height = wh[1];
                        return std::nullopt;
                      },
                      [](const DaemonConfig& c) -> std::optional<std::string> {
                        return ShowNumbers(std::array<int, 2>{c.scan.image_width, c.scan.image_height});
                      }});
    const std::vector<Field> rest = {
        CW_FIELD(diagnostics, threads),
        CW_FIELD(diagnostics, queue_frames),
        CW_FIELD(diagnostics, neighbours),
        CW_FIELD(diagnostics, require_consistency),
        CW_FIELD(diagnostics, consistency_px),
        CW_FIELD(diagnostics, visible_occlusion),
        CW_FIELD(diagnostics, row_change_fraction),
        CW_FIELD(diagnostics, heatmaps),
        CW_FIELD(diagnostics, onnx_model),
        CW_FIELD(diagnostics, weights),
        CW_FIELD(diagnostics, robust),
        CW_FIELD(diagnostics, translation_first),
        CW_FIELD(diagnostics, klt_levels),
        CW_FIELD(diagnostics, max_iterations),
        CW_FIELD(diagnostics, min_unchanged_share),
        CW_FIELD(metrics, bind),
        CW_FIELD(health, success_ratio_warn),
        CW_FIELD(health, success_ratio_error),
        CW_FIELD(health, success_drop_warn),
        CW_FIELD(health, success_drop_window_hours),
        CW_FIELD(health, drift_px_per_step_warn),
        CW_FIELD(health, drift_px_per_step_error),
        CW_FIELD(health, correction_px_warn),
        CW_FIELD(health, correction_px_error),
        CW_FIELD(health, affine_deviation_warn),
        CW_FIELD(health, affine_deviation_error),
        CW_FIELD(health, seconds_without_scan_warn),
        CW_FIELD(health, seconds_without_scan_error),
        CW_FIELD(health, driver_down_seconds),
        CW_FIELD(health, min_pairs),
        CW_FIELD(health, storage_free_gb_warn),
        CW_FIELD(health, storage_free_gb_error),
        CW_FIELD(health, mapping_queue_warn),
        CW_FIELD(retention, keep_scans),
        CW_FIELD(retention, max_gb),
        CW_FIELD(mapping, backend),
        CW_FIELD(mapping, command),
        CW_FIELD(mapping, extra_args),
        CW_FIELD(mapping, nice),
        CW_FIELD(mapping, fuse_last),
        CW_FIELD(mapping, partition),
        CW_FIELD(mapping, chunk),
        CW_FIELD(mapping, cpus_per_task),
        CW_FIELD(mapping, sbatch_args),
        CW_FIELD(mapping, poll_seconds),
        CW_FIELD(mapping, submit_retry_seconds),
    };
    f.insert(f.end(), rest.begin(), rest.end());
    return f;
  }();
  return fields;
}

#undef CW_FIELD

const Field* FindField(std::string_view key) {
  for (const Field& f : Fields()) {
    if (f.key == key) return &f;
  }
  return nullptr;
}

std::vector<std::string> Sections() {
  std::vector<std::string> out;
  for (const Field& f : Fields()) {
    std::string s = f.key.substr(0, f.key.find('.'));
    if (std::find(out.begin(), out.end(), s) == out.end()) out.push_back(s);
  }
  return out;
}

size_t EditDistance(std::string_view a, std::string_view b) {
  std::vector<size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

// " (did you mean camera.exposure_us?)" or "".
std::string Suggestion(const std::string& section, const std::string& name) {
  std::string best;
  size_t best_distance = 3;  // at most two edits
  for (const Field& f : Fields()) {
    const std::string fsection = f.key.substr(0, f.key.find('.'));
    const std::string fname = f.key.substr(f.key.find('.') + 1);
    if (fname == name && fsection != section) return " (it belongs in [" + fsection + "]: " + f.key + ")";
    if (fsection != section) continue;
    const size_t d = EditDistance(name, fname);
    if (d < best_distance) {
      best_distance = d;
      best = f.key;
    }
  }
  return best.empty() ? "" : " (did you mean " + best + "?)";
}

std::string SectionSuggestion(const std::string& name) {
  for (const std::string& s : Sections()) {
    if (EditDistance(name, s) <= 2) return " (did you mean [" + s + "]?)";
  }
  std::string all;
  for (const std::string& s : Sections()) all += (all.empty() ? "" : ", ") + ("[" + s + "]");
  return " (sections: " + all + ")";
}

// ---- validation -----------------------------------------------------------------------------------

bool Finite(double v) { return std::isfinite(v); }

std::string Got(double v) { return " (got " + ShowDouble(v) + ")"; }
std::string Got(int v) { return " (got " + std::to_string(v) + ")"; }
std::string Got(const std::string& v) { return " (got " + ShowString(v) + ")"; }

bool HasControlChars(const std::string& s) {
  return std::any_of(s.begin(), s.end(), [](unsigned char c) { return c < 0x20 || c == 0x7f; });
}

// The option name in a DiagnoseOptions / KltOptions / OnnxHeatmapOptions
// IsValid message, to the key that sets it here.
std::string DiagnosticsKeyFor(const std::string& message) {
  static const std::pair<const char*, const char*> kMap[] = {
      {"preprocess.levels", "diagnostics.klt_levels"}, {"klt: levels", "diagnostics.klt_levels"},
      {"klt: max_iterations", "diagnostics.max_iterations"},
      {"klt: min_unchanged_share", "diagnostics.min_unchanged_share"}, {"onnx: ", "diagnostics.onnx_model"},
      {"weights: ", "diagnostics.weights"}, {"neighbours", "diagnostics.neighbours"},
      {"consistency_px", "diagnostics.consistency_px"}, {"visible_occlusion", "diagnostics.visible_occlusion"},
      {"row_change_fraction", "diagnostics.row_change_fraction"}, {"threads", "diagnostics.threads"}};
  for (const auto& [prefix, key] : kMap) {
    if (message.rfind(prefix, 0) == 0) return key;
  }
  return "diagnostics";
}

}  // namespace

DiagnoseOptions DiagnosticsSection::ToDiagnoseOptions() const {
  DiagnoseOptions o;
  o.threads = threads;
  o.neighbours = neighbours;
  o.require_consistency = require_consistency;
  o.consistency_px = consistency_px;
  o.visible_occlusion = visible_occlusion;
  o.row_change_fraction = row_change_fraction;
  o.heatmaps = heatmaps;
  o.onnx.model_path = onnx_model;
  o.weights.scheme = weights;
  o.klt.robust = robust;
  o.klt.translation_first = translation_first;
  o.klt.levels = klt_levels;
  o.klt.max_iterations = max_iterations;
  o.klt.min_unchanged_share = min_unchanged_share;
  // The pyramid must reach the KLT's levels; an out-of-range klt_levels is
  // left for KltOptions::IsValid to name.
  o.preprocess.levels = std::max(o.preprocess.levels, std::clamp(klt_levels, 1, 8));
  return o;
}


namespace {

using AddProblem = std::function<void(const std::string& key, const std::string& message)>;

// the state directory and the labels (they become Prometheus label values)
void DaemonAndLabelProblems(const DaemonConfig& c, const AddProblem& add) {
  if (c.daemon.state_dir.empty() || c.daemon.state_dir.front() != '/') {
    add("daemon.state_dir", "must be an absolute path" + Got(c.daemon.state_dir));
  }
  if (HasControlChars(c.labels.robot) || c.labels.robot.size() > 64) add("labels.robot", "must be one line of at most 64 characters");
  if (HasControlChars(c.labels.side) || c.labels.side.size() > 64) add("labels.side", "must be one line of at most 64 characters");
}

// [camera]
void CameraProblems(const DaemonConfig& c, const AddProblem& add) {
  const CameraSection& cam = c.camera;
  if (!(Finite(cam.exposure_us) && cam.exposure_us > 0 && cam.exposure_us <= 1e7)) {
    add("camera.exposure_us", "must be > 0 and <= 10000000 (10 s)" + Got(cam.exposure_us));
  }
  if (!(Finite(cam.gain_db) && cam.gain_db >= 0 && cam.gain_db <= 60)) {
    add("camera.gain_db", "must be in [0, 60]" + Got(cam.gain_db));
  }
  const SensorRegion& r = cam.region;
  if (r.x < 0 || r.y < 0 || r.width < 0 || r.height < 0) {
    add("camera.region", "x, y, width and height must be >= 0");
  } else if ((r.width == 0) != (r.height == 0)) {
    add("camera.region", "width and height must both be 0 (full sensor) or both > 0");
  } else if (r.width == 0 && (r.x != 0 || r.y != 0)) {
    add("camera.region", "an offset needs a width and height");
  }
  if (cam.packet_size != 0 && (cam.packet_size < 576 || cam.packet_size > 65535)) {
    add("camera.packet_size", "must be 0 (negotiate) or in 576..65535 bytes" + Got(cam.packet_size));
  }
  if (cam.socket_buffer_bytes != 0 && (cam.socket_buffer_bytes < 65536 || cam.socket_buffer_bytes > (1 << 30))) {
    add("camera.socket_buffer_bytes", "must be 0 (automatic) or in 65536..1073741824" + Got(cam.socket_buffer_bytes));
  }
  if (cam.frame_timeout_ms < 10 || cam.frame_timeout_ms > 600000) {
    add("camera.frame_timeout_ms", "must be in 10..600000" + Got(cam.frame_timeout_ms));
  }
  if (cam.v4l2_format != "GREY" && cam.v4l2_format != "Y16") {
    add("camera.v4l2_format", "must be \"GREY\" or \"Y16\"" + Got(cam.v4l2_format));
  } else if (cam.driver == CameraDriver::kV4l2) {
    const PixelFormat delivered = cam.v4l2_format == "Y16" ? PixelFormat::kMono16 : PixelFormat::kMono8;
    if (delivered != cam.pixel_format) {
      add("camera.pixel_format", std::string("must be ") + PixelFormatName(delivered) + " with v4l2_format = \"" +
                                     cam.v4l2_format + "\"" + Got(std::string(PixelFormatName(cam.pixel_format))));
    }
  }
  if (cam.driver == CameraDriver::kV4l2 && (cam.v4l2_device.empty() || cam.v4l2_device.front() != '/')) {
    add("camera.v4l2_device", "must be an absolute device path" + Got(cam.v4l2_device));
  }
}

// [positions], with the camera it must pair with
void PositionProblems(const DaemonConfig& c, const AddProblem& add) {
  const CameraSection& cam = c.camera;
  const bool camera_replay = cam.driver == CameraDriver::kReplay;
  const bool positions_replay = c.positions.driver == PositionDriver::kReplay;
  if (camera_replay && !positions_replay) {
    add("positions.driver", std::string("a replayed camera needs the replayed positions: camera.driver is \"") +
                                CameraDriverName(cam.driver) + "\", positions.driver is \"" +
                                PositionDriverName(c.positions.driver) + "\"");
  }
  if (positions_replay && !camera_replay && c.replay.speed <= 0) {
    // Recorded gantry motion for a live camera: the reports are re-timed onto the wall clock.
    add("replay.speed", "must be > 0 when a live camera (camera.driver \"" + std::string(CameraDriverName(cam.driver)) +
                            "\") takes its positions from the replay" + Got(c.replay.speed));
  }
  if (c.positions.driver == PositionDriver::kSocketCan &&
      (c.positions.interface.empty() || c.positions.interface.size() > 15 ||
       c.positions.interface.find_first_of("/ \t") != std::string::npos)) {
    add("positions.interface", "must be a network interface name of 1..15 characters" + Got(c.positions.interface));
  }
  if (!c.positions.dbc_file.empty() && c.positions.dbc_file.front() != '/') {
    add("positions.dbc_file", "must be an absolute path (or empty for the default 0x310 layout)" + Got(c.positions.dbc_file));
  }
  if (c.positions.dbc_file.empty() && c.positions.position_id == c.positions.control_id) {
    add("positions.control_id", "must differ from positions.position_id");
  }
  if (!(Finite(c.positions.rate_hz) && c.positions.rate_hz > 0 && c.positions.rate_hz <= 10000)) {
    add("positions.rate_hz", "must be > 0 and <= 10000" + Got(c.positions.rate_hz));
  }
}

// [gpio]
void GpioProblems(const DaemonConfig& c, const AddProblem& add) {
  const bool any_line = c.gpio.scan_active_line.has_value() || c.gpio.fault_line.has_value();
  if (c.gpio.scan_active_line && (*c.gpio.scan_active_line < 0 || *c.gpio.scan_active_line > 1023)) {
    add("gpio.scan_active_line", "must be a line offset in 0..1023" + Got(*c.gpio.scan_active_line));
  }
  if (c.gpio.fault_line && (*c.gpio.fault_line < 0 || *c.gpio.fault_line > 1023)) {
    add("gpio.fault_line", "must be a line offset in 0..1023" + Got(*c.gpio.fault_line));
  }
  if (c.gpio.scan_active_line && c.gpio.fault_line && *c.gpio.scan_active_line == *c.gpio.fault_line) {
    add("gpio.fault_line", "must differ from gpio.scan_active_line");
  }
  if (any_line && c.gpio.chip.empty()) {
    add(c.gpio.scan_active_line ? "gpio.scan_active_line" : "gpio.fault_line", "needs gpio.chip");
  }
  if (!c.gpio.chip.empty() && !any_line) add("gpio.chip", "is set but neither scan_active_line nor fault_line is");
}

// [replay]
void ReplayProblems(const DaemonConfig& c, const AddProblem& add) {
  const bool camera_replay = c.camera.driver == CameraDriver::kReplay;
  if (!(Finite(c.replay.speed) && c.replay.speed >= 0 && c.replay.speed <= 1000)) {
    add("replay.speed", "must be 0 (as fast as possible) or a factor up to 1000" + Got(c.replay.speed));
  }
  if (camera_replay && c.replay.scans.empty()) add("replay.scans", "must name at least one scan directory with the replay driver");
  for (const std::string& s : c.replay.scans) {
    if (s.empty()) add("replay.scans", "has an empty entry");
  }
}

// [scan]
void ScanProblems(const DaemonConfig& c, const AddProblem& add) {
  if (!(Finite(c.scan.inactivity_timeout_s) && c.scan.inactivity_timeout_s >= 1 && c.scan.inactivity_timeout_s <= 3600)) {
    add("scan.inactivity_timeout_s", "must be in [1, 3600]" + Got(c.scan.inactivity_timeout_s));
  }
  if (!(Finite(c.scan.clock_step_threshold_ms) &&
        (c.scan.clock_step_threshold_ms == 0 ||
         (c.scan.clock_step_threshold_ms >= 10 && c.scan.clock_step_threshold_ms <= 3600000)))) {
    add("scan.clock_step_threshold_ms", "must be 0 (off) or in [10, 3600000]" + Got(c.scan.clock_step_threshold_ms));
  }
  if (!(Finite(c.scan.pixel_size_um) && c.scan.pixel_size_um > 0 && c.scan.pixel_size_um <= 10000)) {
    add("scan.pixel_size_um", "must be > 0 and <= 10000" + Got(c.scan.pixel_size_um));
  }
  if (c.scan.mm_to_px) {
    const auto& m = *c.scan.mm_to_px;
    if (!std::all_of(m.begin(), m.end(), Finite) || std::abs(m[0] * m[3] - m[1] * m[2]) < 1e-9) {
      add("scan.mm_to_px", "must be finite and invertible");
    }
  }
  if (c.scan.image_width < 16 || c.scan.image_width > 65535 || c.scan.image_height < 16 || c.scan.image_height > 65535) {
    add("scan.image_size", "width and height must be in 16..65535");
  }
}

// [diagnostics]: the daemon-only knobs here, the registration ones through DiagnoseOptions::IsValid (the ranges `combwatch diagnose` enforces)
void DiagnosticsProblems(const DaemonConfig& c, const AddProblem& add) {
  if (c.diagnostics.queue_frames < 2 || c.diagnostics.queue_frames > 100000) {
    add("diagnostics.queue_frames", "must be in 2..100000" + Got(c.diagnostics.queue_frames));
  }
  if (c.diagnostics.heatmaps == HeatmapSource::kOnnx && c.diagnostics.onnx_model.empty()) {
    add("diagnostics.onnx_model", "must name an .onnx file when diagnostics.heatmaps = \"onnx\"");
  } else {
    std::string why;
    if (!c.diagnostics.ToDiagnoseOptions().IsValid(&why)) add(DiagnosticsKeyFor(why), why);
  }
}

// [metrics], [health] (the rules' own checks, keyed by their field: the key under [health]) and [retention]
void ServingProblems(const DaemonConfig& c, const AddProblem& add) {
  if (auto bind = ParseHostPort(c.metrics.bind); !bind.ok()) add("metrics.bind", bind.error().message);
  for (const auto& [field, message] : c.health.Problems("health.")) add("health." + field, message);
  if (c.retention.keep_scans < 0) add("retention.keep_scans", "must be >= 0 (0 = no count limit)" + Got(c.retention.keep_scans));
  if (!(Finite(c.retention.max_gb) && c.retention.max_gb >= 0)) {
    add("retention.max_gb", "must be >= 0 (0 = no size limit)" + Got(c.retention.max_gb));
  }
}

// [mapping]
void MappingProblems(const DaemonConfig& c, const AddProblem& add) {
  if (!c.mapping.command.empty() && c.mapping.command.front() != '/') {
    add("mapping.command", "must be an absolute path (or empty for the installed combwatch)" + Got(c.mapping.command));
  }
  if (c.mapping.nice < 0 || c.mapping.nice > 19) add("mapping.nice", "must be in 0..19" + Got(c.mapping.nice));
  if (c.mapping.fuse_last != 0 && (c.mapping.fuse_last < 2 || c.mapping.fuse_last > 50))
    add("mapping.fuse_last", "must be 0 (off) or in 2..50" + Got(c.mapping.fuse_last));
  for (const std::string& a : c.mapping.extra_args) {
    if (a.empty()) add("mapping.extra_args", "has an empty argument");
  }
  if (c.mapping.partition.find_first_of(" \t\n'\"") != std::string::npos)
    add("mapping.partition", "must not contain blanks or quotes" + Got(c.mapping.partition));
  if (c.mapping.chunk < 1 || c.mapping.chunk > 1000000) add("mapping.chunk", "must be in 1..1000000" + Got(c.mapping.chunk));
  if (c.mapping.cpus_per_task < 1 || c.mapping.cpus_per_task > 1024)
    add("mapping.cpus_per_task", "must be in 1..1024" + Got(c.mapping.cpus_per_task));
  for (const std::string& a : c.mapping.sbatch_args) {
    if (a.empty()) add("mapping.sbatch_args", "has an empty argument");
    else if (a.rfind("--array", 0) == 0 || a.rfind("--dependency", 0) == 0 || a.rfind("--output", 0) == 0 ||
             a.rfind("--parsable", 0) == 0)
      add("mapping.sbatch_args", "'" + a + "' is set by combwatch itself");
  }
  if (!(Finite(c.mapping.poll_seconds) && c.mapping.poll_seconds >= 0.1 && c.mapping.poll_seconds <= 3600))
    add("mapping.poll_seconds", "must be in 0.1..3600" + Got(c.mapping.poll_seconds));
  if (!(Finite(c.mapping.submit_retry_seconds) && c.mapping.submit_retry_seconds >= 0.1 &&
        c.mapping.submit_retry_seconds <= 86400))
    add("mapping.submit_retry_seconds", "must be in 0.1..86400" + Got(c.mapping.submit_retry_seconds));
}

}  // namespace

std::vector<ConfigProblem> DaemonConfig::Problems() const {
  std::vector<ConfigProblem> p;
  const AddProblem add = [&p](const std::string& key, const std::string& message) { p.push_back({key, message}); };
  for (auto* section : {DaemonAndLabelProblems, CameraProblems, PositionProblems, GpioProblems, ReplayProblems,
                        ScanProblems, DiagnosticsProblems, ServingProblems, MappingProblems}) {
    section(*this, add);
  }
  return p;
}

bool DaemonConfig::IsValid(std::string* error) const {
  const std::vector<ConfigProblem> p = Problems();
  if (p.empty()) return true;
  *error = p.front().key + ": " + p.front().message;
  return false;
}

// ---- loading --------------------------------------------------------------------------------------

namespace {

std::string Where(const std::string& source, const toml::source_region& region) {
  if (region.begin.line == 0) return source;
  return source + ":" + std::to_string(region.begin.line) + ":" + std::to_string(region.begin.column);
}

}  // namespace

Result<DaemonConfig> ParseDaemonConfig(std::string_view text, const std::string& source,
                                       std::vector<std::string>* all_problems) {
  // Problems in file order; those without a place (a default involved in a
  // cross-field check) after them.
  struct Located {
    toml::source_position at;
    std::string text;
  };
  std::vector<Located> problems;
  auto report = [&](const toml::source_region& region, const std::string& what) {
    problems.push_back({region.begin, Where(source, region) + ": " + what});
  };
  auto finish = [&]() -> Result<DaemonConfig> {
    std::stable_sort(problems.begin(), problems.end(), [](const Located& a, const Located& b) {
      const auto key = [](const toml::source_position& p) {
        return std::pair(p.line == 0 ? std::numeric_limits<uint32_t>::max() : uint32_t(p.line), uint32_t(p.column));
      };
      return key(a.at) < key(b.at);
    });
    std::vector<std::string> lines;
    for (const Located& p : problems) lines.push_back(p.text);
    if (all_problems) *all_problems = lines;
    return Error{lines.front()};
  };

  toml::table root;
  try {
    root = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    report(e.source(), std::string(e.description()));
    return finish();
  }

  DaemonConfig config;
  std::map<std::string, toml::source_region> written;  // key -> where its value is
  const std::vector<std::string> sections = Sections();
  for (auto&& [section_key, section_node] : root) {
    const std::string section(section_key.str());
    if (std::find(sections.begin(), sections.end(), section) == sections.end()) {
      report(section_key.source(), section + ": unknown " + (section_node.is_table() ? "section" : "key") +
                                       SectionSuggestion(section));
      continue;
    }
    const toml::table* table = section_node.as_table();
    if (table == nullptr) {
      report(section_node.source(), section + ": " + Expected(("a section [" + section + "]").c_str(), section_node));
      continue;
    }
    for (auto&& [key, node] : *table) {
      const std::string name(key.str());
      const std::string dotted = section + "." + name;
      const Field* field = FindField(dotted);
      if (field == nullptr) {
        report(key.source(), dotted + ": unknown key" + Suggestion(section, name));
        continue;
      }
      if (auto error = field->read(node, config)) {
        report(node.source(), dotted + ": " + *error);
        continue;
      }
      written[dotted] = node.source();
    }
  }

  for (const ConfigProblem& p : config.Problems()) {
    auto it = written.find(p.key);
    report(it != written.end() ? it->second : toml::source_region{}, p.key + ": " + p.message);
  }
  if (!problems.empty()) return finish();
  if (all_problems) all_problems->clear();
  return config;
}

Result<DaemonConfig> LoadDaemonConfig(const std::filesystem::path& path, std::vector<std::string>* all_problems) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    Error e{path.string() + ": is a directory, not a configuration file"};
    if (all_problems) *all_problems = {e.message};
    return e;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    Error e{path.string() + ": cannot open the configuration file: " + std::strerror(errno)};
    if (all_problems) *all_problems = {e.message};
    return e;
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) {
    Error e{path.string() + ": read error"};
    if (all_problems) *all_problems = {e.message};
    return e;
  }
  return ParseDaemonConfig(text.str(), path.string(), all_problems);
}

std::vector<std::pair<std::string, std::string>> FlattenConfig(const DaemonConfig& config) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const Field& f : Fields()) {
    if (auto v = f.show(config)) out.emplace_back(f.key, *v);
  }
  return out;
}

std::vector<std::string> ConfigKeys() {
  std::vector<std::string> out;
  for (const Field& f : Fields()) out.push_back(f.key);
  return out;
}

std::vector<std::string> DifferingKeys(const DaemonConfig& a, const DaemonConfig& b) {
  std::vector<std::string> out;
  for (const Field& f : Fields()) {
    if (f.show(a) != f.show(b)) out.push_back(f.key);
  }
  return out;
}

ReloadableSettings ReloadableSettings::From(const DaemonConfig& config) {
  ReloadableSettings s;
  s.log_level = config.daemon.log_level;
  s.health = config.health;
  return s;
}

Result<Reload> ReloadSettings(const std::filesystem::path& path, const DaemonConfig& running) {
  Result<DaemonConfig> loaded = LoadDaemonConfig(path);
  if (!loaded.ok()) return loaded.error();
  Reload reload;
  reload.config = std::move(loaded).value();
  reload.settings = ReloadableSettings::From(reload.config);
  for (const std::string& key : DifferingKeys(running, reload.config)) {
    if (key == "daemon.log_level" || key.rfind("health.", 0) == 0) continue;
    reload.restart_required.push_back(key);
  }
  return reload;
}

}  // namespace combwatch::daemon
