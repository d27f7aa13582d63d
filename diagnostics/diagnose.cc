#include "diagnostics/diagnose.h"

#include "diagnostics/stream.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <numeric>
#include <optional>
#include <sstream>
#include <thread>

#include "core/io/json_file.h"

namespace combwatch {

bool DiagnoseOptions::IsValid(std::string* error) const {
  std::string why;
  if (neighbours < 1 || neighbours > 8) { *error = "neighbours must be in 1..8"; return false; }
  if (!(consistency_px > 0)) { *error = "consistency_px must be > 0"; return false; }
  if (visible_occlusion < 0 || visible_occlusion > 1) { *error = "visible_occlusion must be in [0, 1]"; return false; }
  if (!(row_change_fraction > 0 && row_change_fraction < 1)) { *error = "row_change_fraction must be in (0, 1)"; return false; }
  if (threads < 0 || threads > 256) { *error = "threads must be in 0..256"; return false; }
  if (!weights.IsValid(&why)) { *error = "weights: " + why; return false; }
  if (!preprocess.IsValid(&why)) { *error = "preprocess: " + why; return false; }
  if (!klt.IsValid(&why)) { *error = "klt: " + why; return false; }
  if (preprocess.levels < klt.levels) { *error = "preprocess.levels must be >= klt.levels"; return false; }
  if (heatmaps == HeatmapSource::kOnnx && !onnx.IsValid(&why)) { *error = "onnx: " + why; return false; }
  return true;
}

Stats Stats::Of(std::vector<double> v) {
  Stats s;
  s.count = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto quantile = [&](double q) {
    const double pos = q * double(v.size() - 1);
    const size_t lo = size_t(std::floor(pos));
    const size_t hi = std::min(lo + 1, v.size() - 1);
    return v[lo] + (pos - double(lo)) * (v[hi] - v[lo]);
  };
  s.median = quantile(0.5);
  s.p95 = quantile(0.95);
  s.mean = std::accumulate(v.begin(), v.end(), 0.0) / double(v.size());
  double ss = 0;
  for (double x : v) ss += (x - s.mean) * (x - s.mean);
  s.std = std::sqrt(ss / double(v.size()));
  return s;
}

namespace {

// Closure error of a triangle: T_ik against T_ij T_jk at the points of a 5x5
// grid over frame k that T_ik maps inside frame i (the three-way overlap,
// where all three pairs were measured). Measuring over the whole frame
// instead also caught a heatmap-weighted pair in a bee cluster whose affine
// part was wrong at the corners, but it rejected a quarter of the right pairs
// of the BeesBook 2016 scan (77% accepted against 100%): extrapolated corners
// carry each pair's small affine error.
std::optional<double> ClosureError(const Affine2& t_ij, const Affine2& t_jk, const Affine2& t_ik, int w, int h) {
  const Affine2 composed = t_ij * t_jk;
  double worst = -1;
  for (int gy = 0; gy <= 4; ++gy) {
    for (int gx = 0; gx <= 4; ++gx) {
      const double u = 0.25 * gx * (w - 1), v = 0.25 * gy * (h - 1);
      double x1, y1, x2, y2;
      t_ik.Apply(u, v, &x1, &y1);
      if (x1 < 0 || y1 < 0 || x1 > w - 1 || y1 > h - 1) continue;
      composed.Apply(u, v, &x2, &y2);
      worst = std::max(worst, std::hypot(x1 - x2, y1 - y2));
    }
  }
  if (worst < 0) return std::nullopt;
  return worst;
}

}  // namespace

void ApplyRowConsistency(const Scan& scan, const RowAssignment& rows, const DiagnoseOptions& options,
                         std::vector<PairDiagnosis>& pairs) {
  std::map<std::pair<int, int>, size_t> by_frames;
  for (size_t p = 0; p < pairs.size(); ++p) by_frames[{pairs[p].i, pairs[p].j}] = p;
  std::vector<char> corroborated(pairs.size(), 0), contradicted(pairs.size(), 0), in_triangle(pairs.size(), 0);
  std::vector<std::array<size_t, 3>> failing;  // triangles that did not close
  for (const auto& row : rows.rows) {
    for (size_t a = 0; a + 2 < row.size(); ++a) {
      for (size_t b = a + 1; b < row.size() && b - a <= size_t(options.neighbours); ++b) {
        for (size_t c = b + 1; c < row.size() && c - a <= size_t(options.neighbours); ++c) {
          const int fi = scan.frames[row[a]].index, fj = scan.frames[row[b]].index, fk = scan.frames[row[c]].index;
          auto ij = by_frames.find({fi, fj}), jk = by_frames.find({fj, fk}), ik = by_frames.find({fi, fk});
          if (ij == by_frames.end() || jk == by_frames.end() || ik == by_frames.end()) continue;
          const size_t e[3] = {ij->second, jk->second, ik->second};
          for (size_t x : e) in_triangle[x] = 1;
          // Witnesses need only be aligned over the overlap; each pair's own
          // success still needs its criterion (determination included).
          if (!pairs[e[0]].klt.aligned || !pairs[e[1]].klt.aligned || !pairs[e[2]].klt.aligned) continue;
          const auto err = ClosureError(pairs[e[0]].klt.T, pairs[e[1]].klt.T, pairs[e[2]].klt.T, scan.meta.width,
                                        scan.meta.height);
          if (!err) continue;
          if (*err <= options.consistency_px) {
            for (size_t x : e) corroborated[x] = 1;
          } else {
            failing.push_back({e[0], e[1], e[2]});
          }
        }
      }
    }
  }
  // A triangle that does not close has a wrong pair. It blames the pairs no
  // closing triangle vouches for; when all three have one, it blames all
  // three (two pairs through the same crowded frame can share its bias and
  // agree while both are wrong; the third pair exposes them). Blaming all
  // three always cost 72 right pairs of bench/carpet_sweep.sh and saved no
  // wrong one.
  for (const auto& t : failing) {
    const bool any_unvouched = !corroborated[t[0]] || !corroborated[t[1]] || !corroborated[t[2]];
    for (size_t x : t)
      if (!any_unvouched || !corroborated[x]) contradicted[x] = 1;
  }
  for (size_t p = 0; p < pairs.size(); ++p) {
    PairDiagnosis& d = pairs[p];
    // A contradiction outweighs a corroboration (see the blame above).
    if (contradicted[p]) d.consistency = Consistency::kContradicted;
    else if (corroborated[p]) d.consistency = Consistency::kCorroborated;
    else if (in_triangle[p]) d.consistency = Consistency::kUncorroborated;
    else d.consistency = Consistency::kUnchecked;
    const bool consistent = d.consistency == Consistency::kCorroborated || d.consistency == Consistency::kUnchecked;
    d.success = d.criterion && (!options.require_consistency || consistent);
  }
}

Result<Diagnosis> DiagnoseScan(const Scan& scan, const DiagnoseOptions& options, const DiagnoseProgress& progress) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"diagnose options: " + why};

  std::shared_ptr<const HeatmapProvider> provider;
  HeatmapSource source = options.heatmaps;
  if (source == HeatmapSource::kAuto) source = scan.has_heatmaps ? HeatmapSource::kScan : HeatmapSource::kNone;
  if (source == HeatmapSource::kScan) {
    if (!scan.has_heatmaps) return Error{scan.dir.string() + ": --heatmaps scan, but the scan has no heatmaps/"};
    provider = std::make_shared<ScanHeatmapProvider>();
  } else if (source == HeatmapSource::kOnnx) {
    auto onnx = OnnxHeatmapProvider::Create(options.onnx);
    if (!onnx.ok()) return onnx.error();
    provider = std::move(onnx).value();
  }

  // A recorded scan is the stream fed as fast as the workers take it.
  StreamOptions stream;
  stream.block_when_full = true;
  stream.heatmap_source = HeatmapSourceName(source);
  auto diagnosis = DiagnosisStream::Create(scan.meta, options, stream);
  if (!diagnosis.ok()) return diagnosis.error();
  size_t total_pairs = 0;
  for (const auto& row : AssignRows(scan, options.row_change_fraction).rows)
    for (size_t a = 0; a < row.size(); ++a) total_pairs += std::min<size_t>(size_t(options.neighbours), row.size() - 1 - a);
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    if (progress) progress(std::min((*diagnosis)->pairs_done(), total_pairs), total_pairs);
    StreamFrame f;
    f.entry = scan.frames[k];
    f.position_mm = scan.frame_position_mm[k];
    f.image = [&scan, k] { return LoadFrameImage(scan, k); };
    if (provider) f.heatmap = [&scan, k, provider](const cv::Mat& image) { return provider->Heatmap(scan, k, image); };
    (*diagnosis)->AddFrame(std::move(f));
  }
  return (*diagnosis)->Finish(scan, progress);
}

ScanSummary Summarise(const Scan& scan, const RowAssignment& rows, const std::vector<PairDiagnosis>& pairs,
                      const DiagnoseOptions& options) {
  ScanSummary s;
  s.frames = scan.frames.size();
  s.positioned_frames = size_t(std::count_if(rows.row_of.begin(), rows.row_of.end(), [](int r) { return r >= 0; }));
  s.rows = rows.rows.size();
  s.pixel_size_um = scan.meta.pixel_size_um;
  s.pairs_total = pairs.size();
  std::vector<double> cx, cy, cn, aff, rot, scl, shr;
  size_t criterion = 0;
  double occlusion_sum = 0;
  struct DirAcc { size_t pairs = 0, ok = 0; double sx = 0, sy = 0; };
  DirAcc fwd, rev;
  std::vector<RowSummary> row_summaries(rows.rows.size());
  std::vector<size_t> row_ok(rows.rows.size(), 0);
  for (size_t r = 0; r < rows.rows.size(); ++r) {
    row_summaries[r].row = int(r);
    row_summaries[r].direction = rows.row_direction[r];
    row_summaries[r].frames = rows.rows[r].size();
  }
  for (const PairDiagnosis& p : pairs) {
    if (p.consistency == Consistency::kContradicted) ++s.contradicted;
    if (p.step != 1) continue;
    ++s.pairs;
    criterion += p.criterion;
    occlusion_sum += p.occlusion;
    if (p.occlusion <= options.visible_occlusion) {
      ++s.visible_pairs;
      s.success_ratio_visible += p.success;
    }
    DirAcc& dir = p.direction > 0 ? fwd : rev;
    dir.pairs++;
    RowSummary& rs = row_summaries[size_t(p.row)];
    rs.pairs++;
    if (!p.success) continue;
    ++s.successes;
    dir.ok++;
    dir.sx += p.correction_px[0];
    dir.sy += p.correction_px[1];
    row_ok[size_t(p.row)]++;
    rs.mean_correction_px[0] += p.correction_px[0];
    rs.mean_correction_px[1] += p.correction_px[1];
    cx.push_back(std::abs(p.correction_px[0]));
    cy.push_back(std::abs(p.correction_px[1]));
    cn.push_back(std::hypot(p.correction_px[0], p.correction_px[1]));
    // The affine figures from pairs that measured the affine part: a
    // translation-only pair's identity would read as a perfect mount.
    if (p.klt.model == KltModel::kTranslation) continue;
    aff.push_back(p.affine_deviation);
    rot.push_back(p.parts.rotation_rad);
    scl.push_back(p.parts.ScaleDeviation());
    shr.push_back(p.parts.shear);
  }
  s.success_ratio = s.pairs ? double(s.successes) / double(s.pairs) : 0.0;
  s.criterion_ratio = s.pairs ? double(criterion) / double(s.pairs) : 0.0;
  s.success_ratio_visible = s.visible_pairs ? s.success_ratio_visible / double(s.visible_pairs) : 0.0;
  s.mean_occlusion = s.pairs ? occlusion_sum / double(s.pairs) : 0.0;
  s.correction_x = Stats::Of(cx);
  s.correction_y = Stats::Of(cy);
  s.correction_norm = Stats::Of(cn);
  s.affine_deviation = Stats::Of(aff);
  s.rotation_rad = Stats::Of(rot);
  s.scale_deviation = Stats::Of(scl);
  s.shear = Stats::Of(shr);
  auto dir_summary = [](const DirAcc& a) {
    DirectionSummary d;
    d.pairs = a.pairs;
    d.success_ratio = a.pairs ? double(a.ok) / double(a.pairs) : 0.0;
    if (a.ok) d.drift_px_per_step = {a.sx / double(a.ok), a.sy / double(a.ok)};
    return d;
  };
  s.forward = dir_summary(fwd);
  s.reverse = dir_summary(rev);
  for (size_t r = 0; r < row_summaries.size(); ++r) {
    RowSummary& rs = row_summaries[r];
    rs.success_ratio = rs.pairs ? double(row_ok[r]) / double(rs.pairs) : 0.0;
    if (row_ok[r]) {
      rs.mean_correction_px[0] /= double(row_ok[r]);
      rs.mean_correction_px[1] /= double(row_ok[r]);
    }
  }
  s.rows_detail = std::move(row_summaries);
  return s;
}

namespace {

nlohmann::json StatsJson(const Stats& s, double scale = 1.0) {
  return {{"median", s.median * scale}, {"mean", s.mean * scale}, {"std", s.std * scale}, {"p95", s.p95 * scale},
          {"count", s.count}};
}

Stats StatsFromJson(const nlohmann::json& j) {
  Stats s;
  s.median = j.value("median", 0.0);
  s.mean = j.value("mean", 0.0);
  s.std = j.value("std", 0.0);
  s.p95 = j.value("p95", 0.0);
  s.count = j.value("count", size_t{0});
  return s;
}

nlohmann::json DirectionJson(const DirectionSummary& d, double um_per_px) {
  return {{"pairs", d.pairs},
          {"success_ratio", d.success_ratio},
          {"drift_px_per_step", {d.drift_px_per_step[0], d.drift_px_per_step[1]}},
          {"drift_um_per_step", {d.drift_px_per_step[0] * um_per_px, d.drift_px_per_step[1] * um_per_px}}};
}

// ScanIssue::ToString back: "file:line: message" or "file: message".
ScanIssue IssueFromString(const std::string& text) {
  ScanIssue issue;
  const size_t sep = text.find(": ");
  if (sep == std::string::npos) {
    issue.message = text;
    return issue;
  }
  std::string where = text.substr(0, sep);
  issue.message = text.substr(sep + 2);
  const size_t colon = where.rfind(':');
  if (colon != std::string::npos && colon + 1 < where.size() &&
      where.find_first_not_of("0123456789", colon + 1) == std::string::npos && where[colon + 1] != '0') {
    issue.line = std::stoi(where.substr(colon + 1));
    where.resize(colon);
  }
  issue.file = where;
  return issue;
}

DirectionSummary DirectionFromJson(const nlohmann::json& j) {
  DirectionSummary d;
  d.pairs = j.value("pairs", size_t{0});
  d.success_ratio = j.value("success_ratio", 0.0);
  if (j.contains("drift_px_per_step")) d.drift_px_per_step = {j["drift_px_per_step"][0], j["drift_px_per_step"][1]};
  return d;
}

}  // namespace

nlohmann::json ToJson(const Diagnosis& d) {
  const ScanSummary& s = d.summary;
  const double um = s.pixel_size_um;
  nlohmann::json pairs = nlohmann::json::array();
  for (const PairDiagnosis& p : d.pairs) {
    const auto t = p.klt.T.ToArray();
    pairs.push_back({{"i", p.i},
                     {"j", p.j},
                     {"kind", p.kind},
                     {"success", p.success},
                     {"iterations", p.klt.iterations},
                     {"e_grad", p.klt.e_grad},
                     {"occlusion", p.occlusion},
                     {"T", t},
                     {"correction_px", {p.correction_px[0], p.correction_px[1]}},
                     {"affine_deviation", p.affine_deviation},
                     {"step", p.step},
                     {"row", p.row},
                     {"direction", p.direction > 0 ? "forward" : "reverse"},
                     {"criterion", p.criterion},
                     {"aligned", p.klt.aligned},
                     {"consistency", ConsistencyName(p.consistency)},
                     {"converged", p.klt.converged},
                     {"inlier_share", p.klt.inlier_share},
                     {"changed_share", p.klt.changed_share},
                     {"predicted_error_px", p.klt.predicted_error_px},
                     {"model", NameOf(p.klt.model)},
                     {"occlusion_source", p.occlusion_from_heatmap ? "heatmap" : "model-free"},
                     {"rotation_rad", p.parts.rotation_rad},
                     {"scale_deviation", p.parts.ScaleDeviation()},
                     {"shear", p.parts.shear},
                     {"T_odometry", p.T_odometry.ToArray()},
                     {"failure", p.klt.failure},
                     {"seconds", p.seconds}});
  }
  nlohmann::json rows = nlohmann::json::array();
  for (const RowSummary& r : s.rows_detail) {
    rows.push_back({{"row", r.row},
                    {"direction", r.direction > 0 ? "forward" : "reverse"},
                    {"frames", r.frames},
                    {"pairs", r.pairs},
                    {"success_ratio", r.success_ratio},
                    {"mean_correction_px", {r.mean_correction_px[0], r.mean_correction_px[1]}}});
  }
  nlohmann::json summary = {
      {"pairs", s.pairs},
      {"success_ratio", s.success_ratio},
      {"correction_px",
       {{"x", StatsJson(s.correction_x)}, {"y", StatsJson(s.correction_y)}, {"norm", StatsJson(s.correction_norm)}}},
      {"affine_deviation", StatsJson(s.affine_deviation)},
      {"correction_um",
       {{"x", StatsJson(s.correction_x, um)}, {"y", StatsJson(s.correction_y, um)},
        {"norm", StatsJson(s.correction_norm, um)}}},
      {"rotation_rad", StatsJson(s.rotation_rad)},
      {"scale_deviation", StatsJson(s.scale_deviation)},
      {"shear", StatsJson(s.shear)},
      {"pairs_total", s.pairs_total},
      {"successes", s.successes},
      {"criterion_ratio", s.criterion_ratio},
      {"contradicted", s.contradicted},
      {"visible_pairs", s.visible_pairs},
      {"success_ratio_visible", s.success_ratio_visible},
      {"mean_occlusion", s.mean_occlusion},
      {"frames", s.frames},
      {"positioned_frames", s.positioned_frames},
      {"rows", s.rows},
      {"by_direction", {{"forward", DirectionJson(s.forward, um)}, {"reverse", DirectionJson(s.reverse, um)}}},
      {"per_row", rows},
      {"pixel_size_um", um},
      {"seconds", s.seconds}};
  nlohmann::json issues = nlohmann::json::array();
  for (const ScanIssue& i : d.issues) issues.push_back(i.ToString());
  return {{"format", kDiagnosticsFormat}, {"scan_id", d.scan_id}, {"robot", d.robot},   {"side", d.side},
          {"heatmaps", d.heatmap_source}, {"pairs", pairs},       {"summary", summary}, {"issues", issues}};
}

Result<Diagnosis> ReadDiagnosisFile(const std::filesystem::path& path) {
  auto j = ReadJsonFile(path);
  if (!j.ok()) return j.error();
  auto d = DiagnosisFromJson(*j);
  if (!d.ok()) return Error{path.string() + ": " + d.error().message};
  return d;
}

Result<Diagnosis> DiagnosisFromJson(const nlohmann::json& j) {
  try {
    if (j.value("format", "") != kDiagnosticsFormat) {
      return Error{"diagnostics.json: format is not " + std::string(kDiagnosticsFormat)};
    }
    Diagnosis d;
    d.scan_id = j.value("scan_id", "");
    d.robot = j.value("robot", "");
    d.side = j.value("side", "");
    d.heatmap_source = j.value("heatmaps", "");
    for (const auto& p : j.at("pairs")) {
      PairDiagnosis q;
      q.i = p.at("i");
      q.j = p.at("j");
      q.kind = p.value("kind", "intra");
      q.success = p.at("success");
      q.criterion = p.value("criterion", q.success);
      q.klt.success = q.criterion;
      q.klt.aligned = p.value("aligned", q.criterion);
      q.klt.iterations = p.value("iterations", 0);
      q.klt.e_grad = p.value("e_grad", 1.0);
      q.klt.inlier_share = p.value("inlier_share", 0.0);
      q.klt.converged = p.value("converged", false);
      q.klt.failure = p.value("failure", "");
      q.klt.changed_share = p.value("changed_share", q.klt.changed_share);
      q.klt.predicted_error_px = p.value("predicted_error_px", q.klt.predicted_error_px);
      q.klt.model = EnumFromName<KltModel>(p.value("model", "affine")).value_or(KltModel::kAffine);
      if (p.contains("consistency") && !ParseConsistency(p["consistency"].get<std::string>(), &q.consistency)) {
        return Error{"diagnostics.json: pair " + std::to_string(q.i) + "-" + std::to_string(q.j) +
                     ": unknown consistency \"" + p["consistency"].get<std::string>() + "\""};
      }
      q.occlusion_from_heatmap = p.value("occlusion_source", "model-free") == "heatmap";
      q.occlusion = p.value("occlusion", 0.0);
      q.klt.T = Affine2::FromArray(p.at("T").get<std::array<double, 6>>());
      if (p.contains("T_odometry")) q.T_odometry = Affine2::FromArray(p["T_odometry"].get<std::array<double, 6>>());
      q.correction_px = p.at("correction_px").get<std::array<double, 2>>();
      q.affine_deviation = p.value("affine_deviation", 0.0);
      q.step = p.value("step", 1);
      q.row = p.value("row", 0);
      q.direction = p.value("direction", "forward") == "reverse" ? -1 : 1;
      q.parts = Decompose(q.klt.T);
      q.seconds = p.value("seconds", 0.0);
      d.pairs.push_back(q);
    }
    const auto& s = j.at("summary");
    ScanSummary& out = d.summary;
    out.pairs = s.at("pairs");
    out.success_ratio = s.at("success_ratio");
    out.correction_x = StatsFromJson(s.at("correction_px").at("x"));
    out.correction_y = StatsFromJson(s.at("correction_px").at("y"));
    out.correction_norm = StatsFromJson(s.at("correction_px").at("norm"));
    out.affine_deviation = StatsFromJson(s.at("affine_deviation"));
    if (s.contains("rotation_rad")) out.rotation_rad = StatsFromJson(s["rotation_rad"]);
    if (s.contains("scale_deviation")) out.scale_deviation = StatsFromJson(s["scale_deviation"]);
    if (s.contains("shear")) out.shear = StatsFromJson(s["shear"]);
    out.pairs_total = s.value("pairs_total", out.pairs);
    out.successes = s.value("successes", size_t{0});
    out.criterion_ratio = s.value("criterion_ratio", 0.0);
    out.contradicted = s.value("contradicted", size_t{0});
    out.visible_pairs = s.value("visible_pairs", size_t{0});
    out.success_ratio_visible = s.value("success_ratio_visible", 0.0);
    out.mean_occlusion = s.value("mean_occlusion", 0.0);
    out.frames = s.value("frames", size_t{0});
    out.positioned_frames = s.value("positioned_frames", size_t{0});
    out.rows = s.value("rows", size_t{0});
    out.pixel_size_um = s.value("pixel_size_um", 0.0);
    out.seconds = s.value("seconds", 0.0);
    if (s.contains("by_direction")) {
      out.forward = DirectionFromJson(s["by_direction"].value("forward", nlohmann::json::object()));
      out.reverse = DirectionFromJson(s["by_direction"].value("reverse", nlohmann::json::object()));
    }
    if (s.contains("per_row")) {
      for (const auto& r : s["per_row"]) {
        RowSummary row;
        row.row = r.value("row", 0);
        row.direction = r.value("direction", "forward") == "reverse" ? -1 : 1;
        row.frames = r.value("frames", size_t{0});
        row.pairs = r.value("pairs", size_t{0});
        row.success_ratio = r.value("success_ratio", 0.0);
        if (r.contains("mean_correction_px"))
          row.mean_correction_px = r["mean_correction_px"].get<std::array<double, 2>>();
        out.rows_detail.push_back(row);
      }
    }
    if (j.contains("issues"))
      for (const auto& i : j["issues"]) d.issues.push_back(IssueFromString(i.get<std::string>()));
    return d;
  } catch (const nlohmann::json::exception& e) {
    return Error{std::string("diagnostics.json: ") + e.what()};
  }
}

std::string FormatSummary(const Diagnosis& d) {
  const ScanSummary& s = d.summary;
  const double um = s.pixel_size_um;
  char buf[512];
  std::ostringstream o;
  o << "scan " << d.scan_id << " (robot " << d.robot << ", side " << d.side << ", heatmaps " << d.heatmap_source
    << ")\n";
  std::snprintf(buf, sizeof buf, "  frames %zu (%zu positioned) in %zu rows, %zu adjacent pairs (%zu registered)\n",
                s.frames, s.positioned_frames, s.rows, s.pairs, s.pairs_total);
  o << buf;
  std::snprintf(buf, sizeof buf,
                "  registration success %.1f%% (%.1f%% over %zu pairs with occlusion <= 60%%; criterion alone %.1f%%, "
                "%zu contradicted by their row)\n",
                100 * s.success_ratio, 100 * s.success_ratio_visible, s.visible_pairs, 100 * s.criterion_ratio,
                s.contradicted);
  o << buf;
  std::snprintf(buf, sizeof buf,
                "  odometry correction |x| median %.2f px (%.0f um) p95 %.2f px, |y| median %.2f px (%.0f um) p95 "
                "%.2f px, norm median %.2f px\n",
                s.correction_x.median, s.correction_x.median * um, s.correction_x.p95, s.correction_y.median,
                s.correction_y.median * um, s.correction_y.p95, s.correction_norm.median);
  o << buf;
  std::snprintf(buf, sizeof buf, "  drift per step: forward (%+.2f, %+.2f) px, reverse (%+.2f, %+.2f) px\n",
                s.forward.drift_px_per_step[0], s.forward.drift_px_per_step[1], s.reverse.drift_px_per_step[0],
                s.reverse.drift_px_per_step[1]);
  o << buf;
  std::snprintf(buf, sizeof buf,
                "  affine deviation median %.4f (rotation %.2f mrad, scale %+.4f, shear %+.4f)\n",
                s.affine_deviation.median, 1000 * s.rotation_rad.median, s.scale_deviation.median, s.shear.median);
  o << buf;
  std::snprintf(buf, sizeof buf, "  mean occlusion %.0f%%, %zu issues, %.1f s\n", 100 * s.mean_occlusion,
                d.issues.size(), s.seconds);
  o << buf;
  return o.str();
}

}  // namespace combwatch
