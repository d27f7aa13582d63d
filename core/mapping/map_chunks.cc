#include "core/mapping/map_chunks.h"

#include "core/io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cctype>
#include <cstring>
#include <fstream>
#include <sstream>

namespace combwatch {

namespace fs = std::filesystem;

size_t ChunkCount(size_t candidates, size_t chunk_pairs) {
  if (chunk_pairs == 0) return 0;
  return (candidates + chunk_pairs - 1) / chunk_pairs;
}

std::pair<size_t, size_t> ChunkRange(size_t chunk, size_t chunk_pairs, size_t candidates) {
  const size_t begin = std::min(candidates, chunk * chunk_pairs);
  return {begin, std::min(candidates, begin + chunk_pairs)};
}

std::string ChunkFileName(size_t chunk) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "chunk-%06zu.edges", chunk);
  return buf;
}

uint64_t CandidateFingerprint(const MapGraph& graph) {
  uint64_t h = 1469598103934665603ull;
  auto mix = [&h](uint64_t v) {
    for (int b = 0; b < 8; ++b) {
      h ^= (v >> (8 * b)) & 0xff;
      h *= 1099511628211ull;
    }
  };
  mix(graph.pairs.size());
  for (const MapPair& p : graph.pairs) {
    mix(uint64_t(uint32_t(p.i)));
    mix(uint64_t(uint32_t(p.j)));
    mix(p.kind == PairKind::kIntra ? 1 : 2);
  }
  return h;
}

namespace {

std::string Hex(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%a", v);
  return buf;
}

std::string Encode(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '%' || c == ',' || c == '\n' || c == '\r') {
      char buf[4];
      std::snprintf(buf, sizeof buf, "%%%02X", unsigned(static_cast<unsigned char>(c)));
      out += buf;
    } else {
      out += c;
    }
  }
  return out;
}

bool Decode(const std::string& s, std::string* out) {
  out->clear();
  for (size_t k = 0; k < s.size(); ++k) {
    if (s[k] != '%') {
      *out += s[k];
      continue;
    }
    if (k + 2 >= s.size()) return false;
    const std::string hex = s.substr(k + 1, 2);
    if (hex.size() != 2 || !std::isxdigit(static_cast<unsigned char>(hex[0])) ||
        !std::isxdigit(static_cast<unsigned char>(hex[1])))
      return false;
    *out += char(std::strtol(hex.c_str(), nullptr, 16));
    k += 2;
  }
  return true;
}

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> fields;
  size_t start = 0;
  for (;;) {
    const size_t comma = line.find(',', start);
    fields.push_back(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) return fields;
    start = comma + 1;
  }
}

bool ParseDouble(const std::string& s, double* v) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

bool ParseInt(const std::string& s, long long* v, long long lo, long long hi) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  *v = std::strtoll(s.c_str(), &end, 10);
  return end == s.c_str() + s.size() && errno == 0 && *v >= lo && *v <= hi;
}

bool ParseBool(const std::string& s, bool* v) {
  if (s != "0" && s != "1") return false;
  *v = s == "1";
  return true;
}

}  // namespace

std::string ChunkFileText(const MapGraph& graph, size_t chunk, size_t begin, size_t end, size_t issues_from) {
  std::ostringstream o;
  char fp[32];
  std::snprintf(fp, sizeof fp, "%016llx", static_cast<unsigned long long>(CandidateFingerprint(graph)));
  o << kMapChunkFormat << '\n';
  o << "chunk," << chunk << ',' << begin << ',' << end << ',' << graph.pairs.size() << ',' << fp << '\n';
  o << "stats," << graph.frames_prepared << ',' << Hex(graph.prepare_seconds) << ',' << Hex(graph.seconds) << '\n';
  for (size_t q = begin; q < end; ++q) {
    const MapPair& p = graph.pairs[q];
    const KltResult& k = p.klt;
    o << "pair," << q << ',' << p.i << ',' << p.j << ',' << PairKindName(p.kind) << ',' << int(p.registered) << ','
      << int(p.recovery_tried) << ',' << Encode(p.recovered_by) << ',' << int(k.success) << ',' << int(k.converged)
      << ',' << k.iterations << ',' << Hex(k.e_grad) << ',' << Hex(k.inlier_share) << ',' << Hex(k.overlap_share)
      << ',' << Hex(k.changed_share) << ',' << Hex(k.predicted_error_px) << ',' << k.pixels;
    for (double v : k.T.ToArray()) o << ',' << Hex(v);
    o << ',' << Hex(p.e_grad_odometry) << ',' << Hex(p.occlusion);
    for (double v : p.overlap_box) o << ',' << Hex(v);
    o << ',' << Encode(k.failure) << '\n';
  }
  for (size_t n = issues_from; n < graph.issues.size(); ++n) {
    const ScanIssue& issue = graph.issues[n];
    o << "issue," << issue.line << ',' << Encode(issue.file) << ',' << Encode(issue.message) << '\n';
  }
  o << "end," << (end - begin) << '\n';
  return o.str();
}


Status RunMapChunk(const Scan& scan, const MappingOptions& options, size_t chunk, size_t chunk_pairs,
                   const fs::path& path, const MappingProgress& progress) {
  if (chunk_pairs == 0) return Error{"chunk size must be > 0"};
  auto graph = BuildCandidatePairs(scan, options);
  if (!graph.ok()) return graph.error();
  const size_t chunks = ChunkCount(graph->pairs.size(), chunk_pairs);
  if (chunk >= chunks) {
    return Error{"chunk " + std::to_string(chunk) + " does not exist: the scan has " +
                 std::to_string(graph->pairs.size()) + " candidate pairs, " + std::to_string(chunks) +
                 " chunks of " + std::to_string(chunk_pairs)};
  }
  const auto [begin, end] = ChunkRange(chunk, chunk_pairs, graph->pairs.size());
  const size_t issues_from = graph->issues.size();
  Status st = RegisterCandidatePairs(scan, options, &*graph, begin, end, progress);
  if (!st.ok()) return st;
  return WriteFileAtomically(path, ChunkFileText(*graph, chunk, begin, end, issues_from));
}

Result<MapGraph> MergeChunkFiles(const Scan& scan, const MappingOptions& options, const std::vector<fs::path>& files) {
  auto built = BuildCandidatePairs(scan, options);
  if (!built.ok()) return built.error();
  MapGraph g = std::move(built).value();
  char fp_text[32];
  std::snprintf(fp_text, sizeof fp_text, "%016llx", static_cast<unsigned long long>(CandidateFingerprint(g)));
  const std::string fingerprint = fp_text;
  const long long candidates = (long long)g.pairs.size();
  std::vector<int> owner(g.pairs.size(), -1);  // index into files
  std::vector<std::string> seen_issues;
  for (const auto& issue : g.issues) seen_issues.push_back(issue.ToString());
  double chunk_seconds = 0;

  for (size_t f = 0; f < files.size(); ++f) {
    const std::string name = files[f].string();
    std::ifstream in(files[f]);
    if (!in) return Error::At(name, 0, "cannot read");
    std::string line;
    int number = 0;
    auto bad = [&](const std::string& what) { return Error::At(name, number, what); };
    if (!std::getline(in, line) || (++number, line != kMapChunkFormat))
      return Error::At(name, 1, std::string("not a ") + kMapChunkFormat + " file");
    long long begin = -1, end = -1, pairs_read = 0;
    bool ended = false;
    while (std::getline(in, line)) {
      ++number;
      if (ended) return bad("record after the end record");
      const std::vector<std::string> v = Split(line);
      const std::string& type = v[0];
      if (type == "chunk") {
        long long chunk = 0, total = 0;
        if (v.size() != 6 || !ParseInt(v[1], &chunk, 0, 1 << 30) || !ParseInt(v[2], &begin, 0, candidates) ||
            !ParseInt(v[3], &end, begin, candidates) || !ParseInt(v[4], &total, 0, 1ll << 40))
          return bad("malformed chunk record");
        if (total != candidates || v[5] != fingerprint)
          return bad("made for another candidate list (" + v[4] + " pairs, fingerprint " + v[5] + "; this scan and options have " +
                     std::to_string(candidates) + ", " + fingerprint + ")");
      } else if (type == "stats") {
        long long prepared = 0;
        double prepare = 0, wall = 0;
        if (v.size() != 4 || !ParseInt(v[1], &prepared, 0, 1ll << 40) || !ParseDouble(v[2], &prepare) ||
            !ParseDouble(v[3], &wall))
          return bad("malformed stats record");
        g.frames_prepared += size_t(prepared);
        g.prepare_seconds += prepare;
        chunk_seconds += wall;
      } else if (type == "pair") {
        if (begin < 0) return bad("pair before the chunk record");
        if (v.size() != 30) return bad("pair record needs 30 fields, has " + std::to_string(v.size()));
        long long q = 0, i = 0, j = 0, iterations = 0, pixels = 0;
        if (!ParseInt(v[1], &q, begin, end - 1)) return bad("pair index " + v[1] + " outside the chunk's range");
        MapPair& p = g.pairs[size_t(q)];
        if (!ParseInt(v[2], &i, 0, 1ll << 31) || !ParseInt(v[3], &j, 0, 1ll << 31) || i != p.i || j != p.j ||
            v[4] != PairKindName(p.kind))
          return bad("pair " + v[1] + " is " + v[2] + "-" + v[3] + " " + v[4] + ", the candidate list has " +
                     std::to_string(p.i) + "-" + std::to_string(p.j) + " " + PairKindName(p.kind));
        if (owner[size_t(q)] >= 0)
          return bad("pair " + v[1] + " is also in " + files[size_t(owner[size_t(q)])].string());
        KltResult k;
        std::array<double, 6> t{};
        bool ok = ParseBool(v[5], &p.registered) && ParseBool(v[6], &p.recovery_tried) &&
                  Decode(v[7], &p.recovered_by) && ParseBool(v[8], &k.success) && ParseBool(v[9], &k.converged) &&
                  ParseInt(v[10], &iterations, 0, 1 << 30) && ParseDouble(v[11], &k.e_grad) &&
                  ParseDouble(v[12], &k.inlier_share) && ParseDouble(v[13], &k.overlap_share) &&
                  ParseDouble(v[14], &k.changed_share) && ParseDouble(v[15], &k.predicted_error_px) &&
                  ParseInt(v[16], &pixels, 0, 1ll << 31);
        for (size_t n = 0; ok && n < 6; ++n) ok = ParseDouble(v[17 + n], &t[n]);
        ok = ok && ParseDouble(v[23], &p.e_grad_odometry) && ParseDouble(v[24], &p.occlusion);
        for (size_t n = 0; ok && n < 4; ++n) ok = ParseDouble(v[25 + n], &p.overlap_box[n]);
        ok = ok && Decode(v[29], &k.failure);
        if (!ok) return bad("malformed pair record");
        k.iterations = int(iterations);
        k.pixels = int(pixels);
        k.T = Affine2::FromArray(t);
        p.klt = std::move(k);
        owner[size_t(q)] = int(f);
        ++pairs_read;
      } else if (type == "issue") {
        long long issue_line = 0;
        ScanIssue issue;
        if (v.size() != 4 || !ParseInt(v[1], &issue_line, 0, 1 << 30) || !Decode(v[2], &issue.file) ||
            !Decode(v[3], &issue.message))
          return bad("malformed issue record");
        issue.line = int(issue_line);
        // A frame that failed to load fails in every chunk that needs it: report it once.
        const std::string text = issue.ToString();
        if (std::find(seen_issues.begin(), seen_issues.end(), text) == seen_issues.end()) {
          seen_issues.push_back(text);
          g.issues.push_back(std::move(issue));
        }
      } else if (type == "end") {
        long long count = 0;
        if (v.size() != 2 || !ParseInt(v[1], &count, 0, candidates) || count != pairs_read || count != end - begin)
          return bad("end record does not match the " + std::to_string(pairs_read) + " pairs read");
        ended = true;
      } else {
        return bad("unknown record '" + type + "'");
      }
    }
    if (!ended) return Error::At(name, number, "truncated: no end record");
    g.planned_peak_frames = std::max(g.planned_peak_frames, PlannedPeakFrames(g, size_t(begin), size_t(end)));
  }

  std::string missing;
  size_t missing_count = 0;
  for (size_t q = 0; q < owner.size();) {
    if (owner[q] >= 0) {
      ++q;
      continue;
    }
    size_t r = q;
    while (r < owner.size() && owner[r] < 0) ++r;
    if (missing_count < 8) missing += (missing.empty() ? "" : ", ") + std::to_string(q) + ".." + std::to_string(r - 1);
    ++missing_count;
    q = r;
  }
  if (missing_count)
    return Error{"pairs " + missing + (missing_count > 8 ? ", ..." : "") + " (of " + std::to_string(candidates) +
                 ") are in no chunk file"};
  g.seconds = chunk_seconds;
  return g;
}

}  // namespace combwatch
