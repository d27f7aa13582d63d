#include "core/pointcloud/pointcloud.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "core/io/atomic_file.h"

namespace combwatch::pointcloud {
namespace {

// ---- small text helpers ----------------------------------------------------

std::vector<std::string> SplitWords(const std::string& line) {
  std::vector<std::string> words;
  std::istringstream in(line);
  std::string w;
  while (in >> w) words.push_back(w);
  return words;
}

bool ParseDouble(const std::string& s, double* out) {
  // strtod accepts "nan" and "inf" (PCD writes nan for the holes of organised clouds).
  if (s.empty()) return false;
  char* end = nullptr;
  *out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

bool ParseSize(const std::string& s, uint64_t* out) {
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  return ec == std::errc() && p == s.data() + s.size();
}

// Reads one header line starting at *pos ("\n" or "\r\n" ended); false at end of data.
bool NextLine(const std::string& bytes, size_t* pos, std::string* line) {
  if (*pos >= bytes.size()) return false;
  size_t end = bytes.find('\n', *pos);
  if (end == std::string::npos) end = bytes.size();
  *line = bytes.substr(*pos, end - *pos);
  if (!line->empty() && line->back() == '\r') line->pop_back();
  *pos = std::min(bytes.size(), end + 1);
  return true;
}

Result<std::string> Slurp(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error::At(path.string(), 0, "cannot open for reading");
  std::ostringstream buf;
  buf << in.rdbuf();
  if (in.bad()) return Error::At(path.string(), 0, "read error");
  return buf.str();
}

Status WriteBytes(const std::filesystem::path& path, const std::string& bytes) {
  return WriteFileAtomically(path, bytes);
}

// ---- scalar types shared by both formats ----------------------------------

enum class Kind { kInt, kUint, kFloat };
struct Scalar {
  Kind kind = Kind::kFloat;
  int bytes = 4;
};

// Decodes one scalar at p (host order when swap is false).
double Decode(const uint8_t* p, Scalar t, bool swap) {
  uint8_t b[8];
  std::memcpy(b, p, t.bytes);
  if (swap) std::reverse(b, b + t.bytes);
  switch (t.kind) {
    case Kind::kFloat:
      if (t.bytes == 4) { float f; std::memcpy(&f, b, 4); return f; }
      { double d; std::memcpy(&d, b, 8); return d; }
    case Kind::kInt:
      switch (t.bytes) {
        case 1: { int8_t v; std::memcpy(&v, b, 1); return v; }
        case 2: { int16_t v; std::memcpy(&v, b, 2); return v; }
        case 4: { int32_t v; std::memcpy(&v, b, 4); return v; }
        default: { int64_t v; std::memcpy(&v, b, 8); return static_cast<double>(v); }
      }
    case Kind::kUint:
      switch (t.bytes) {
        case 1: { uint8_t v; std::memcpy(&v, b, 1); return v; }
        case 2: { uint16_t v; std::memcpy(&v, b, 2); return v; }
        case 4: { uint32_t v; std::memcpy(&v, b, 4); return v; }
        default: { uint64_t v; std::memcpy(&v, b, 8); return static_cast<double>(v); }
      }
  }
  return 0;
}

constexpr bool kHostLittle = std::endian::native == std::endian::little;

void AppendFloat(std::string* out, float f, bool big_endian) {
  uint8_t b[4];
  std::memcpy(b, &f, 4);
  if (big_endian == kHostLittle) std::reverse(b, b + 4);
  out->append(reinterpret_cast<const char*>(b), 4);
}

std::string FormatFloat(float f) {
  if (std::isnan(f)) return "nan";
  char buf[32];
  auto [p, ec] = std::to_chars(buf, buf + sizeof buf, f);  // shortest round-trip form
  return std::string(buf, p);
}

// ---- PLY -------------------------------------------------------------------

bool PlyScalar(const std::string& name, Scalar* t) {
  static const struct { const char* name; Kind kind; int bytes; } kTypes[] = {
      {"char", Kind::kInt, 1},    {"int8", Kind::kInt, 1},    {"uchar", Kind::kUint, 1},  {"uint8", Kind::kUint, 1},
      {"short", Kind::kInt, 2},   {"int16", Kind::kInt, 2},   {"ushort", Kind::kUint, 2}, {"uint16", Kind::kUint, 2},
      {"int", Kind::kInt, 4},     {"int32", Kind::kInt, 4},   {"uint", Kind::kUint, 4},   {"uint32", Kind::kUint, 4},
      {"float", Kind::kFloat, 4}, {"float32", Kind::kFloat, 4}, {"double", Kind::kFloat, 8},
      {"float64", Kind::kFloat, 8}};
  for (const auto& k : kTypes) {
    if (name == k.name) { *t = {k.kind, k.bytes}; return true; }
  }
  return false;
}

struct PlyProperty {
  std::string name;
  bool is_list = false;
  Scalar count_type, value_type;
};
struct PlyElement {
  std::string name;
  uint64_t count = 0;
  int line = 0;
  std::vector<PlyProperty> properties;
};

}  // namespace

Result<PointCloud> ParsePly(const std::string& bytes, const std::string& name) {
  size_t pos = 0;
  std::string line;
  int line_no = 0;
  if (!NextLine(bytes, &pos, &line) || line != "ply") return Error::At(name, 1, "not a PLY file (first line must be 'ply')");
  line_no = 1;
  enum class Body { kNone, kAscii, kLittle, kBig } body = Body::kNone;
  std::vector<PlyElement> elements;
  bool ended = false;
  while (NextLine(bytes, &pos, &line)) {
    ++line_no;
    auto w = SplitWords(line);
    if (w.empty()) continue;
    if (w[0] == "comment" || w[0] == "obj_info") continue;
    if (w[0] == "end_header") { ended = true; break; }
    if (w[0] == "format") {
      if (w.size() != 3 || w[2] != "1.0") return Error::At(name, line_no, "bad format line '" + line + "'");
      if (w[1] == "ascii") body = Body::kAscii;
      else if (w[1] == "binary_little_endian") body = Body::kLittle;
      else if (w[1] == "binary_big_endian") body = Body::kBig;
      else return Error::At(name, line_no, "unknown format '" + w[1] + "'");
    } else if (w[0] == "element") {
      uint64_t count = 0;
      if (w.size() != 3 || !ParseSize(w[2], &count)) return Error::At(name, line_no, "bad element line '" + line + "'");
      elements.push_back({w[1], count, line_no, {}});
    } else if (w[0] == "property") {
      if (elements.empty()) return Error::At(name, line_no, "property before any element");
      PlyProperty p;
      if (w.size() == 5 && w[1] == "list") {
        p.is_list = true;
        if (!PlyScalar(w[2], &p.count_type) || !PlyScalar(w[3], &p.value_type) || p.count_type.kind == Kind::kFloat)
          return Error::At(name, line_no, "bad list property '" + line + "'");
        p.name = w[4];
      } else if (w.size() == 3) {
        if (!PlyScalar(w[1], &p.value_type)) return Error::At(name, line_no, "unknown property type '" + w[1] + "'");
        p.name = w[2];
      } else {
        return Error::At(name, line_no, "bad property line '" + line + "'");
      }
      elements.back().properties.push_back(p);
    } else {
      return Error::At(name, line_no, "unknown header keyword '" + w[0] + "'");
    }
  }
  if (!ended) return Error::At(name, line_no, "header has no end_header");
  if (body == Body::kNone) return Error::At(name, line_no, "header has no format line");
  const PlyElement* vertex = nullptr;
  int ix = -1, iy = -1, iz = -1;
  for (const auto& e : elements) {
    if (e.name != "vertex") continue;
    if (vertex) return Error::At(name, e.line, "second vertex element");
    vertex = &e;
    for (size_t i = 0; i < e.properties.size(); ++i) {
      const auto& p = e.properties[i];
      int* slot = p.name == "x" ? &ix : p.name == "y" ? &iy : p.name == "z" ? &iz : nullptr;
      if (!slot) continue;
      if (p.is_list) return Error::At(name, e.line, "vertex property " + p.name + " is a list");
      *slot = static_cast<int>(i);
    }
  }
  if (!vertex) return Error::At(name, 0, "no vertex element in the header");
  if (ix < 0 || iy < 0 || iz < 0) return Error::At(name, vertex->line, "vertex element lacks x, y or z");

  PointCloud cloud;
  const uint64_t remaining = bytes.size() - pos;
  // A count no body could hold is a bad header, not an allocation.
  if (vertex->count > remaining) return Error::At(name, vertex->line, "vertex count " + std::to_string(vertex->count) + " exceeds what the file can hold");
  cloud.points.reserve(vertex->count);
  std::vector<double> values;

  if (body == Body::kAscii) {
    for (const auto& e : elements) {
      for (uint64_t r = 0; r < e.count; ++r) {
        std::string row;
        do {
          if (!NextLine(bytes, &pos, &row))
            return Error::At(name, line_no, "file ends after " + std::to_string(r) + " of " + std::to_string(e.count) + " " + e.name + " rows");
          ++line_no;
        } while (SplitWords(row).empty());
        auto tok = SplitWords(row);
        size_t t = 0;
        values.assign(e.properties.size(), 0.0);
        for (size_t i = 0; i < e.properties.size(); ++i) {
          const auto& p = e.properties[i];
          double v = 0;
          if (t >= tok.size() || !ParseDouble(tok[t], &v)) return Error::At(name, line_no, e.name + " row has too few or bad values");
          ++t;
          if (p.is_list) {
            if (v < 0 || v != std::floor(v)) return Error::At(name, line_no, "bad list count '" + tok[t - 1] + "'");
            for (uint64_t k = 0; k < static_cast<uint64_t>(v); ++k) {
              double dummy;
              if (t >= tok.size() || !ParseDouble(tok[t], &dummy)) return Error::At(name, line_no, "list shorter than its count");
              ++t;
            }
          }
          values[i] = v;
        }
        if (t != tok.size()) return Error::At(name, line_no, e.name + " row has " + std::to_string(tok.size()) + " values, header declares " + std::to_string(t));
        if (&e == vertex) cloud.points.emplace_back(float(values[ix]), float(values[iy]), float(values[iz]));
      }
    }
    while (NextLine(bytes, &pos, &line)) {
      ++line_no;
      if (!SplitWords(line).empty()) return Error::At(name, line_no, "data after the last declared element");
    }
    return cloud;
  }

  const bool swap = (body == Body::kBig) == kHostLittle;
  const uint8_t* data = reinterpret_cast<const uint8_t*>(bytes.data());
  const size_t size = bytes.size();
  for (const auto& e : elements) {
    for (uint64_t r = 0; r < e.count; ++r) {
      values.assign(e.properties.size(), 0.0);
      for (size_t i = 0; i < e.properties.size(); ++i) {
        const auto& p = e.properties[i];
        auto cut = [&] {
          return Error::At(name, 0, "binary body cut short in " + e.name + " " + std::to_string(r) + " of " + std::to_string(e.count) + " (byte " + std::to_string(pos) + " of " + std::to_string(size) + ")");
        };
        if (p.is_list) {
          if (pos + p.count_type.bytes > size) return cut();
          double n = Decode(data + pos, p.count_type, swap);
          pos += p.count_type.bytes;
          if (n < 0) return Error::At(name, 0, "negative list count in " + e.name + " " + std::to_string(r));
          const uint64_t skip = static_cast<uint64_t>(n) * p.value_type.bytes;
          if (pos + skip > size) return cut();
          pos += skip;
        } else {
          if (pos + p.value_type.bytes > size) return cut();
          values[i] = Decode(data + pos, p.value_type, swap);
          pos += p.value_type.bytes;
        }
      }
      if (&e == vertex) cloud.points.emplace_back(float(values[ix]), float(values[iy]), float(values[iz]));
    }
  }
  if (pos != size) return Error::At(name, 0, std::to_string(size - pos) + " bytes after the last declared element");
  return cloud;
}

Status WritePly(const std::filesystem::path& path, const PointCloud& cloud, PlyFormat format) {
  std::string out = "ply\nformat ";
  out += format == PlyFormat::kAscii ? "ascii" : format == PlyFormat::kBinaryLittleEndian ? "binary_little_endian" : "binary_big_endian";
  out += " 1.0\ncomment combwatch\nelement vertex " + std::to_string(cloud.size()) +
         "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  out.reserve(out.size() + cloud.size() * (format == PlyFormat::kAscii ? 36 : 12));
  for (const auto& p : cloud.points) {
    if (format == PlyFormat::kAscii) {
      out += FormatFloat(p.x()) + " " + FormatFloat(p.y()) + " " + FormatFloat(p.z()) + "\n";
    } else {
      const bool big = format == PlyFormat::kBinaryBigEndian;
      for (int k = 0; k < 3; ++k) AppendFloat(&out, p[k], big);
    }
  }
  return WriteBytes(path, out);
}

// ---- LZF -------------------------------------------------------------------

std::vector<uint8_t> LzfCompress(const uint8_t* in, size_t n) {
  constexpr size_t kMaxOffset = 1 << 13;  // 13-bit back reference
  constexpr size_t kMaxMatch = 264;       // 2 + 7 + 255
  constexpr int kHashBits = 14;
  std::vector<uint8_t> out;
  out.reserve(n + n / 32 + 16);
  std::vector<int64_t> table(size_t(1) << kHashBits, -1);
  size_t literal_start = 0;
  auto flush_literals = [&](size_t end) {
    while (literal_start < end) {
      size_t run = std::min<size_t>(32, end - literal_start);
      out.push_back(static_cast<uint8_t>(run - 1));
      out.insert(out.end(), in + literal_start, in + literal_start + run);
      literal_start += run;
    }
  };
  auto hash = [&](size_t i) {
    uint32_t v = (uint32_t(in[i]) << 16) | (uint32_t(in[i + 1]) << 8) | in[i + 2];
    return (v * 2654435761u) >> (32 - kHashBits);
  };
  size_t i = 0;
  while (i + 2 < n) {
    const uint32_t h = hash(i);
    const int64_t ref = table[h];
    table[h] = static_cast<int64_t>(i);
    if (ref >= 0 && i - ref - 1 < kMaxOffset && std::memcmp(in + ref, in + i, 3) == 0) {
      const size_t off = i - ref - 1;
      const size_t max_len = std::min(kMaxMatch, n - i);
      size_t len = 3;
      while (len < max_len && in[ref + len] == in[i + len]) ++len;
      flush_literals(i);
      const size_t l = len - 2;
      if (l < 7) {
        out.push_back(static_cast<uint8_t>((l << 5) | (off >> 8)));
      } else {
        out.push_back(static_cast<uint8_t>((7 << 5) | (off >> 8)));
        out.push_back(static_cast<uint8_t>(l - 7));
      }
      out.push_back(static_cast<uint8_t>(off & 0xff));
      for (size_t k = i + 1; k < i + len && k + 2 < n; ++k) table[hash(k)] = static_cast<int64_t>(k);
      i += len;
      literal_start = i;
    } else {
      ++i;
    }
  }
  flush_literals(n);
  return out;
}

Result<std::vector<uint8_t>> LzfDecompress(const uint8_t* in, size_t n, size_t expected) {
  std::vector<uint8_t> out;
  out.reserve(expected);
  size_t ip = 0;
  while (ip < n) {
    const unsigned ctrl = in[ip++];
    if (ctrl < 32) {
      const size_t run = ctrl + 1;
      if (ip + run > n) return Error{"LZF literal run past the end of the block"};
      if (out.size() + run > expected) return Error{"LZF data decodes past the declared size"};
      out.insert(out.end(), in + ip, in + ip + run);
      ip += run;
    } else {
      size_t len = ctrl >> 5;
      if (len == 7) {
        if (ip >= n) return Error{"LZF back reference cut short"};
        len += in[ip++];
      }
      if (ip >= n) return Error{"LZF back reference cut short"};
      const size_t back = ((ctrl & 0x1f) << 8) + in[ip++] + 1;
      len += 2;
      if (back > out.size()) return Error{"LZF back reference before the start of the data"};
      if (out.size() + len > expected) return Error{"LZF data decodes past the declared size"};
      size_t ref = out.size() - back;
      for (size_t k = 0; k < len; ++k) out.push_back(out[ref + k]);  // may overlap: byte by byte
    }
  }
  if (out.size() != expected)
    return Error{"LZF data decodes to " + std::to_string(out.size()) + " bytes, header declares " + std::to_string(expected)};
  return out;
}

// ---- PCD -------------------------------------------------------------------

namespace {
struct PcdField {
  std::string name;
  Scalar type;
  uint64_t count = 1;
  size_t offset = 0;  // bytes into a point (binary) / first value index (ascii)
};
}  // namespace

Result<PointCloud> ParsePcd(const std::string& bytes, const std::string& name) {
  size_t pos = 0;
  std::string line;
  int line_no = 0;
  std::vector<std::string> fields, sizes, types, counts;
  uint64_t width = 0, height = 0, points = 0;
  bool have_width = false, have_height = false, have_points = false;
  std::string data_kind;
  int fields_line = 0;
  while (NextLine(bytes, &pos, &line)) {
    ++line_no;
    auto w = SplitWords(line);
    if (w.empty() || w[0][0] == '#') continue;
    const std::string key = w[0];
    std::vector<std::string> rest(w.begin() + 1, w.end());
    auto one_number = [&](uint64_t* out) -> Status {
      if (rest.size() != 1 || !ParseSize(rest[0], out)) return Error::At(name, line_no, "bad " + key + " line '" + line + "'");
      return Status::Ok();
    };
    if (key == "VERSION") {
      continue;
    } else if (key == "FIELDS") {
      fields = rest;
      fields_line = line_no;
    } else if (key == "SIZE") {
      sizes = rest;
    } else if (key == "TYPE") {
      types = rest;
    } else if (key == "COUNT") {
      counts = rest;
    } else if (key == "WIDTH") {
      if (auto s = one_number(&width); !s.ok()) return s.error();
      have_width = true;
    } else if (key == "HEIGHT") {
      if (auto s = one_number(&height); !s.ok()) return s.error();
      have_height = true;
    } else if (key == "POINTS") {
      if (auto s = one_number(&points); !s.ok()) return s.error();
      have_points = true;
    } else if (key == "VIEWPOINT") {
      if (rest.size() != 7) return Error::At(name, line_no, "VIEWPOINT needs 7 numbers");
    } else if (key == "DATA") {
      if (rest.size() != 1) return Error::At(name, line_no, "bad DATA line '" + line + "'");
      data_kind = rest[0];
      break;
    } else {
      return Error::At(name, line_no, "unknown header keyword '" + key + "'");
    }
  }
  if (data_kind.empty()) return Error::At(name, line_no, "header has no DATA line");
  if (fields.empty()) return Error::At(name, line_no, "header has no FIELDS");
  if (sizes.size() != fields.size() || types.size() != fields.size())
    return Error::At(name, fields_line, std::to_string(fields.size()) + " FIELDS but " + std::to_string(sizes.size()) + " SIZE and " + std::to_string(types.size()) + " TYPE entries");
  if (!counts.empty() && counts.size() != fields.size())
    return Error::At(name, fields_line, std::to_string(fields.size()) + " FIELDS but " + std::to_string(counts.size()) + " COUNT entries");
  if (!have_width) return Error::At(name, line_no, "header has no WIDTH");
  if (!have_height) height = 1;
  if (!have_points) points = width * height;
  if (width * height != points)
    return Error::At(name, line_no, "WIDTH*HEIGHT = " + std::to_string(width * height) + " but POINTS = " + std::to_string(points));

  std::vector<PcdField> layout;
  size_t point_bytes = 0, point_values = 0;
  int ix = -1, iy = -1, iz = -1;
  for (size_t i = 0; i < fields.size(); ++i) {
    PcdField f;
    f.name = fields[i];
    uint64_t size = 0;
    if (!ParseSize(sizes[i], &size) || (size != 1 && size != 2 && size != 4 && size != 8))
      return Error::At(name, fields_line, "field " + f.name + ": bad SIZE '" + sizes[i] + "'");
    f.type.bytes = static_cast<int>(size);
    if (types[i] == "F") f.type.kind = Kind::kFloat;
    else if (types[i] == "I") f.type.kind = Kind::kInt;
    else if (types[i] == "U") f.type.kind = Kind::kUint;
    else return Error::At(name, fields_line, "field " + f.name + ": bad TYPE '" + types[i] + "'");
    if (f.type.kind == Kind::kFloat && size != 4 && size != 8)
      return Error::At(name, fields_line, "field " + f.name + ": float of size " + sizes[i]);
    if (!counts.empty() && (!ParseSize(counts[i], &f.count) || f.count == 0))
      return Error::At(name, fields_line, "field " + f.name + ": bad COUNT '" + counts[i] + "'");
    f.offset = data_kind == "ascii" ? point_values : point_bytes;
    point_bytes += size * f.count;
    point_values += f.count;
    int* slot = f.name == "x" ? &ix : f.name == "y" ? &iy : f.name == "z" ? &iz : nullptr;
    if (slot) {
      if (f.count != 1) return Error::At(name, fields_line, "field " + f.name + " has COUNT " + std::to_string(f.count));
      *slot = static_cast<int>(layout.size());
    }
    layout.push_back(f);
  }
  if (ix < 0 || iy < 0 || iz < 0) return Error::At(name, fields_line, "FIELDS lacks x, y or z");
  const uint64_t remaining = bytes.size() - pos;

  PointCloud cloud;
  if (data_kind == "ascii") {
    if (points > remaining) return Error::At(name, line_no, "POINTS " + std::to_string(points) + " exceeds what the file can hold");
    cloud.points.reserve(points);
    for (uint64_t r = 0; r < points; ++r) {
      std::string row;
      std::vector<std::string> tok;
      do {
        if (!NextLine(bytes, &pos, &row))
          return Error::At(name, line_no, "file ends after " + std::to_string(r) + " of " + std::to_string(points) + " points");
        ++line_no;
        tok = SplitWords(row);
      } while (tok.empty());
      if (tok.size() != point_values)
        return Error::At(name, line_no, "point has " + std::to_string(tok.size()) + " values, header declares " + std::to_string(point_values));
      double v[3];
      const int idx[3] = {ix, iy, iz};
      for (int k = 0; k < 3; ++k) {
        if (!ParseDouble(tok[layout[idx[k]].offset], &v[k]))
          return Error::At(name, line_no, "bad " + layout[idx[k]].name + " value '" + tok[layout[idx[k]].offset] + "'");
      }
      cloud.points.emplace_back(float(v[0]), float(v[1]), float(v[2]));
    }
    while (NextLine(bytes, &pos, &line)) {
      ++line_no;
      if (!SplitWords(line).empty()) return Error::At(name, line_no, "more points than POINTS declares");
    }
    return cloud;
  }

  const uint8_t* data = reinterpret_cast<const uint8_t*>(bytes.data()) + pos;
  const bool swap = !kHostLittle;  // PCD binary is little-endian
  if (data_kind == "binary") {
    const uint64_t need = points * point_bytes;
    if (remaining < need)
      return Error::At(name, 0, "binary body cut short: " + std::to_string(remaining) + " bytes, " + std::to_string(points) + " points of " + std::to_string(point_bytes) + " bytes need " + std::to_string(need));
    if (remaining > need) return Error::At(name, 0, std::to_string(remaining - need) + " bytes after the declared " + std::to_string(points) + " points");
    cloud.points.resize(points);
    for (uint64_t r = 0; r < points; ++r) {
      const uint8_t* p = data + r * point_bytes;
      cloud.points[r] = Eigen::Vector3f(float(Decode(p + layout[ix].offset, layout[ix].type, swap)),
                                        float(Decode(p + layout[iy].offset, layout[iy].type, swap)),
                                        float(Decode(p + layout[iz].offset, layout[iz].type, swap)));
    }
    return cloud;
  }
  if (data_kind == "binary_compressed") {
    if (remaining < 8) return Error::At(name, 0, "binary_compressed body cut short: no size words");
    uint32_t compressed = 0, uncompressed = 0;
    std::memcpy(&compressed, data, 4);
    std::memcpy(&uncompressed, data + 4, 4);
    if (swap) { compressed = __builtin_bswap32(compressed); uncompressed = __builtin_bswap32(uncompressed); }
    if (uint64_t(uncompressed) != points * point_bytes)
      return Error::At(name, 0, "binary_compressed declares " + std::to_string(uncompressed) + " bytes uncompressed, " + std::to_string(points) + " points need " + std::to_string(points * point_bytes));
    if (remaining - 8 < compressed)
      return Error::At(name, 0, "binary_compressed body cut short: " + std::to_string(remaining - 8) + " of " + std::to_string(compressed) + " compressed bytes");
    if (points == 0) return cloud;
    auto raw = LzfDecompress(data + 8, compressed, uncompressed);
    if (!raw.ok()) return Error::At(name, 0, "binary_compressed: " + raw.error().message);
    // Field-major: all points' first field, then all points' second field, ...
    size_t field_start = 0;
    std::vector<size_t> start(layout.size());
    for (size_t i = 0; i < layout.size(); ++i) {
      start[i] = field_start;
      field_start += points * layout[i].type.bytes * layout[i].count;
    }
    cloud.points.resize(points);
    const uint8_t* u = raw->data();
    for (uint64_t r = 0; r < points; ++r) {
      for (int k = 0; k < 3; ++k) {
        const int f = k == 0 ? ix : k == 1 ? iy : iz;
        cloud.points[r][k] = float(Decode(u + start[f] + r * layout[f].type.bytes, layout[f].type, swap));
      }
    }
    return cloud;
  }
  return Error::At(name, line_no, "unknown DATA kind '" + data_kind + "'");
}

Status WritePcd(const std::filesystem::path& path, const PointCloud& cloud, PcdFormat format) {
  const size_t n = cloud.size();
  std::string out = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " +
                    std::to_string(n) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(n) + "\nDATA ";
  out += format == PcdFormat::kAscii ? "ascii\n" : format == PcdFormat::kBinary ? "binary\n" : "binary_compressed\n";
  if (format == PcdFormat::kAscii) {
    for (const auto& p : cloud.points) out += FormatFloat(p.x()) + " " + FormatFloat(p.y()) + " " + FormatFloat(p.z()) + "\n";
  } else if (format == PcdFormat::kBinary) {
    for (const auto& p : cloud.points)
      for (int k = 0; k < 3; ++k) AppendFloat(&out, p[k], false);
  } else {
    std::string soa;
    soa.reserve(n * 12);
    for (int k = 0; k < 3; ++k)
      for (const auto& p : cloud.points) AppendFloat(&soa, p[k], false);
    auto packed = LzfCompress(reinterpret_cast<const uint8_t*>(soa.data()), soa.size());
    std::string sizes;
    auto word = [&](uint32_t v) {
      uint8_t b[4] = {uint8_t(v), uint8_t(v >> 8), uint8_t(v >> 16), uint8_t(v >> 24)};
      sizes.append(reinterpret_cast<const char*>(b), 4);
    };
    word(static_cast<uint32_t>(packed.size()));
    word(static_cast<uint32_t>(soa.size()));
    out += sizes;
    out.append(reinterpret_cast<const char*>(packed.data()), packed.size());
  }
  return WriteBytes(path, out);
}

Result<PointCloud> ReadPly(const std::filesystem::path& path) {
  auto bytes = Slurp(path);
  if (!bytes.ok()) return bytes.error();
  return ParsePly(*bytes, path.string());
}

Result<PointCloud> ReadPcd(const std::filesystem::path& path) {
  auto bytes = Slurp(path);
  if (!bytes.ok()) return bytes.error();
  return ParsePcd(*bytes, path.string());
}

Result<PointCloud> ReadPointCloud(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  if (ext == ".ply") return ReadPly(path);
  if (ext == ".pcd") return ReadPcd(path);
  return Error::At(path.string(), 0, "unknown point cloud extension (want .ply or .pcd)");
}

PointCloud RemoveNonFinite(const PointCloud& cloud) {
  PointCloud out;
  out.points.reserve(cloud.size());
  for (const auto& p : cloud.points)
    if (p.allFinite()) out.points.push_back(p);
  return out;
}

}  // namespace combwatch::pointcloud
