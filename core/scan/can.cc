#include "core/scan/can.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>

#include "core/scan/scan_internal.h"

namespace combwatch {
namespace {

// SocketCAN flag bits as candump prints them inside an 8-digit id.
constexpr uint32_t kCanErrFlag = 0x20000000U;
constexpr uint32_t kCanEffMask = 0x1FFFFFFFU;
constexpr uint32_t kCanSffMask = 0x7FFU;
constexpr int kClassicMaxLen = 8;
constexpr int kFdMaxLen = 64;
constexpr int64_t kNsPerSecond = 1000000000;

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

using scan_detail::Printable;

bool AllDigits(std::string_view s) {
  if (s.empty()) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  return true;
}

// "sec.frac" with 1..9 fraction digits, exactly to nanoseconds.
std::optional<int64_t> ParseTimestampNs(std::string_view s) {
  const size_t dot = s.find('.');
  if (dot == std::string_view::npos) return std::nullopt;
  const std::string_view sec_text = s.substr(0, dot);
  const std::string_view frac_text = s.substr(dot + 1);
  if (!AllDigits(sec_text) || !AllDigits(frac_text) || frac_text.size() > 9) return std::nullopt;
  int64_t sec = 0;
  const auto r = std::from_chars(sec_text.data(), sec_text.data() + sec_text.size(), sec);
  if (r.ec != std::errc() || r.ptr != sec_text.data() + sec_text.size()) return std::nullopt;
  int64_t frac_ns = 0;
  for (char c : frac_text) frac_ns = frac_ns * 10 + (c - '0');
  for (size_t i = frac_text.size(); i < 9; ++i) frac_ns *= 10;
  if (sec > (std::numeric_limits<int64_t>::max() - frac_ns) / kNsPerSecond) return std::nullopt;
  return sec * kNsPerSecond + frac_ns;
}

// Hex byte pairs, optionally separated by '.' (as can-utils accepts).
// Returns an error text, empty on success.
std::string ParseHexBytes(std::string_view s, int max_len, CanFrame* frame) {
  int len = 0;
  size_t i = 0;
  while (i < s.size()) {
    if (s[i] == '.') {
      ++i;
      continue;
    }
    const int hi = HexValue(s[i]);
    if (hi < 0) return "invalid data character in " + Printable(s);
    if (i + 1 >= s.size() || s[i + 1] == '.') return "odd number of hex digits in data " + Printable(s);
    const int lo = HexValue(s[i + 1]);
    if (lo < 0) return "invalid data character in " + Printable(s);
    if (len >= max_len) return "more than " + std::to_string(max_len) + " data bytes";
    frame->data[len++] = static_cast<uint8_t>(hi * 16 + lo);
    i += 2;
  }
  frame->len = static_cast<uint8_t>(len);
  return {};
}

void AppendHex(std::string* out, unsigned value, int digits) {
  static const char kDigits[] = "0123456789ABCDEF";
  for (int k = digits - 1; k >= 0; --k) out->push_back(kDigits[(value >> (4 * k)) & 0xF]);
}

}  // namespace

Result<CanFrame> ParseCandumpLine(std::string_view line) {
  const std::string_view s = Trim(line);
  if (s.empty()) return Error{"empty candump line"};
  if (s.front() != '(') return Error{"expected \"(seconds.fraction)\" at the start of " + Printable(s)};
  const size_t close = s.find(')');
  if (close == std::string_view::npos) return Error{"unterminated timestamp in " + Printable(s)};

  CanFrame frame;
  const auto ts = ParseTimestampNs(s.substr(1, close - 1));
  if (!ts) return Error{"invalid timestamp " + Printable(s.substr(0, close + 1))};
  frame.timestamp_ns = *ts;

  // Remaining fields: interface, frame, and an optional direction marker (candump -x).
  std::string_view fields[3];
  int field_count = 0;
  std::string_view rest = s.substr(close + 1);
  if (rest.empty() || !IsSpace(rest.front())) return Error{"expected a space after the timestamp"};
  while (true) {
    rest = Trim(rest);
    if (rest.empty()) break;
    if (field_count == 3) return Error{"unexpected trailing text in " + Printable(s)};
    size_t end = 0;
    while (end < rest.size() && !IsSpace(rest[end])) ++end;
    fields[field_count++] = rest.substr(0, end);
    rest.remove_prefix(end);
  }
  if (field_count < 2) return Error{"expected \"(timestamp) interface ID#DATA\", got " + Printable(s)};
  if (field_count == 3 && fields[2] != "T" && fields[2] != "R")
    return Error{"unexpected trailing text " + Printable(fields[2])};

  const std::string_view body = fields[1];
  const size_t hash = body.find('#');
  if (hash == std::string_view::npos) return Error{"missing '#' in frame " + Printable(body)};
  const std::string_view id_text = body.substr(0, hash);
  if (id_text.size() != 3 && id_text.size() != 8)
    return Error{"CAN id " + Printable(id_text) + " must have 3 (standard) or 8 (extended) hex digits"};
  uint32_t raw_id = 0;
  for (char c : id_text) {
    const int v = HexValue(c);
    if (v < 0) return Error{"invalid CAN id " + Printable(id_text)};
    raw_id = raw_id * 16 + static_cast<uint32_t>(v);
  }
  if (id_text.size() == 3) {
    if (raw_id > kCanSffMask) return Error{"standard CAN id " + Printable(id_text) + " above 7FF"};
    frame.id = raw_id;
  } else {
    if ((raw_id & ~(kCanEffMask | kCanErrFlag)) != 0)
      return Error{"CAN id " + Printable(id_text) + " has flag bits other than the error flag"};
    if (raw_id & kCanErrFlag) {
      frame.error = true;  // id holds the error class bits
    } else {
      frame.extended = true;
    }
    frame.id = raw_id & kCanEffMask;
  }

  std::string_view payload = body.substr(hash + 1);
  if (!payload.empty() && payload.front() == '#') {  // CAN FD: ##<flags><data>
    payload.remove_prefix(1);
    if (payload.empty() || HexValue(payload.front()) < 0) return Error{"CAN FD frame without flag nibble"};
    if (frame.error) return Error{"error frame in CAN FD form"};
    frame.fd = true;
    frame.fd_flags = static_cast<uint8_t>(HexValue(payload.front()));
    const std::string err = ParseHexBytes(payload.substr(1), kFdMaxLen, &frame);
    if (!err.empty()) return Error{err};
    return frame;
  }
  if (!payload.empty() && (payload.front() == 'R' || payload.front() == 'r')) {  // remote frame
    if (frame.error) return Error{"error frame marked as remote frame"};
    frame.rtr = true;
    if (payload.size() == 2) {
      const int dlc = HexValue(payload[1]);
      if (dlc < 0 || dlc > kClassicMaxLen) return Error{"invalid remote frame length " + Printable(payload)};
      frame.len = static_cast<uint8_t>(dlc);
    } else if (payload.size() > 2) {
      return Error{"invalid remote frame " + Printable(payload)};
    }
    return frame;
  }
  // candump -8 appends "_<dlc>" for a classic 8-byte frame with a DLC of 9..F.
  const size_t underscore = payload.find('_');
  if (underscore != std::string_view::npos) {
    const std::string_view dlc = payload.substr(underscore + 1);
    if (dlc.size() != 1 || HexValue(dlc[0]) < 9) return Error{"invalid DLC suffix " + Printable(payload)};
    payload = payload.substr(0, underscore);
  }
  const std::string err = ParseHexBytes(payload, kClassicMaxLen, &frame);
  if (!err.empty()) return Error{err};
  if (underscore != std::string_view::npos && frame.len != kClassicMaxLen)
    return Error{"DLC suffix on a frame with fewer than 8 bytes"};
  return frame;
}

std::optional<std::string> ShiftCandumpTimestamp(std::string_view line, int64_t delta_ns) {
  size_t open = 0;  // leading white space as ParseCandumpLine skips it
  while (open < line.size() && IsSpace(line[open])) ++open;
  if (open == line.size() || line[open] != '(') return std::nullopt;
  const size_t close = line.find(')', open);
  if (close == std::string_view::npos) return std::nullopt;
  const auto ts = ParseTimestampNs(line.substr(open + 1, close - open - 1));
  if (!ts || delta_ns > std::numeric_limits<int64_t>::max() - *ts || *ts + delta_ns < 0) return std::nullopt;
  const int64_t shifted = *ts + delta_ns;
  char stamp[48];
  std::snprintf(stamp, sizeof stamp, "(%010lld.%06lld)", static_cast<long long>(shifted / kNsPerSecond),
                static_cast<long long>(shifted % kNsPerSecond / 1000));
  std::string out(line.substr(0, open));
  out += stamp;
  out.append(line.substr(close + 1));
  return out;
}

namespace {

struct ErrorClass {
  uint32_t bit;
  const char* name;
};
// linux/can/error.h: CAN_ERR_TX_TIMEOUT .. CAN_ERR_CNT (the driver checks the
// numbers against the kernel's header).
constexpr ErrorClass kErrorClasses[] = {
    {0x001, "tx_timeout"}, {0x002, "lost_arbitration"}, {0x004, "controller"}, {0x008, "protocol"},
    {0x010, "transceiver"}, {0x020, "ack"},             {0x040, "bus_off"},    {0x080, "bus_error"},
    {0x100, "restarted"},   {0x200, "counter"},
};

}  // namespace

std::vector<std::string> CanErrorClasses(uint32_t error_class_bits) {
  std::vector<std::string> out;
  for (const auto& c : kErrorClasses)
    if (error_class_bits & c.bit) out.emplace_back(c.name);
  if (out.empty()) out.emplace_back("unspecified");
  return out;
}

const std::vector<std::string>& CanErrorClassLabels() {
  static const std::vector<std::string> labels = [] {
    std::vector<std::string> out;
    for (const auto& c : kErrorClasses) out.emplace_back(c.name);
    out.insert(out.end(), {"unspecified", "rx_overflow", "malformed_record"});
    return out;
  }();
  return labels;
}

std::optional<uint32_t> CanErrorClassBit(std::string_view name) {
  for (const auto& c : kErrorClasses)
    if (name == c.name) return c.bit;
  return std::nullopt;
}

std::string FormatCandumpLine(const CanFrame& frame, std::string_view interface) {
  int64_t sec = frame.timestamp_ns / kNsPerSecond;
  int64_t rem = frame.timestamp_ns % kNsPerSecond;
  if (rem < 0) {
    rem += kNsPerSecond;
    --sec;
  }
  char stamp[48];
  std::snprintf(stamp, sizeof stamp, "(%010lld.%06lld) ", static_cast<long long>(sec),
                static_cast<long long>(rem / 1000));
  std::string out = stamp;
  out.append(interface);
  out.push_back(' ');
  if (frame.error) {
    AppendHex(&out, (frame.id & kCanEffMask) | kCanErrFlag, 8);
  } else if (frame.extended) {
    AppendHex(&out, frame.id & kCanEffMask, 8);
  } else {
    AppendHex(&out, frame.id & kCanSffMask, 3);
  }
  const int len = frame.len > kFdMaxLen ? kFdMaxLen : frame.len;
  if (frame.rtr && !frame.fd && !frame.error) {
    out += "#R";
    if (len > 0 && len <= kClassicMaxLen) AppendHex(&out, static_cast<unsigned>(len), 1);
    return out;
  }
  if ((frame.fd || len > kClassicMaxLen) && !frame.error) {
    out += "##";
    AppendHex(&out, frame.fd_flags & 0xFU, 1);
  } else {
    out += "#";
  }
  const int data_len = (frame.error && len > kClassicMaxLen) ? kClassicMaxLen : len;
  for (int i = 0; i < data_len; ++i) AppendHex(&out, frame.data[i], 2);
  return out;
}

// ---------------------------------------------------------------------------
// DBC signals

namespace {

// Calls f(bit) for every bit of the signal, most significant bit first, with
// bit = 8 * byte + bit-in-byte (bit 0 the byte's LSB).
template <typename F>
void ForEachBitMsbFirst(const DbcSignal& s, F&& f) {
  if (s.length <= 0) return;
  if (s.little_endian) {
    // Intel: start_bit is the LSB, the value grows upwards through the frame.
    for (int i = s.length - 1; i >= 0; --i) f(s.start_bit + i);
    return;
  }
  // Motorola: start_bit is the MSB; walk down within a byte, then continue at
  // bit 7 of the next byte (the DBC "sawtooth" numbering).
  int bit = s.start_bit;
  for (int i = 0; i < s.length; ++i) {
    f(bit);
    bit = (bit % 8 == 0) ? bit + 15 : bit - 1;
  }
}

}  // namespace

namespace {
// A signal the parser would accept: 1..64 bits starting inside a 64-byte
// frame. Checked before walking the bits, so that a DbcSignal built by hand
// with a huge start bit cannot overflow `start_bit + i`.
bool PlausibleLayout(const DbcSignal& s) {
  return s.length >= 1 && s.length <= 64 && s.start_bit >= 0 && s.start_bit < 8 * kFdMaxLen;
}
}  // namespace

bool DbcSignal::FitsIn(int len) const {
  if (!PlausibleLayout(*this)) return false;
  bool fits = true;
  ForEachBitMsbFirst(*this, [&](int bit) {
    if (bit < 0 || bit / 8 >= len) fits = false;
  });
  return fits;
}

double DbcSignal::Decode(const uint8_t* data, int len) const {
  if (!PlausibleLayout(*this)) return offset;
  uint64_t raw = 0;
  ForEachBitMsbFirst(*this, [&](int bit) {
    const int byte = bit / 8;
    const uint64_t b = (bit >= 0 && byte < len) ? (data[byte] >> (bit % 8)) & 1U : 0U;
    raw = (raw << 1) | b;
  });
  double value;
  if (is_signed) {
    if (length < 64 && (raw >> (length - 1)) & 1U) raw |= ~uint64_t{0} << length;  // two's complement
    value = static_cast<double>(static_cast<int64_t>(raw));
  } else {
    value = static_cast<double>(raw);
  }
  return factor * value + offset;
}

const DbcSignal* DbcMessage::Signal(std::string_view signal_name) const {
  for (const auto& s : signals)
    if (s.name == signal_name) return &s;
  return nullptr;
}

const DbcMessage* Dbc::Message(std::string_view message_name) const {
  for (const auto& m : messages)
    if (m.name == message_name) return &m;
  return nullptr;
}

// ---------------------------------------------------------------------------
// DBC text

namespace {

constexpr uint32_t kDbcExtendedFlag = 0x80000000U;

bool IsIdentChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
}

// A cursor over one DBC line.
class LineCursor {
 public:
  explicit LineCursor(std::string_view s) : s_(s) {}

  void SkipSpace() {
    while (i_ < s_.size() && IsSpace(s_[i_])) ++i_;
  }
  bool AtEnd() {
    SkipSpace();
    return i_ >= s_.size();
  }
  char Peek() {
    SkipSpace();
    return i_ < s_.size() ? s_[i_] : '\0';
  }
  bool Eat(char c) {
    SkipSpace();
    if (i_ < s_.size() && s_[i_] == c) {
      ++i_;
      return true;
    }
    return false;
  }
  // A character directly at the cursor, without skipping space.
  bool EatHere(char c) {
    if (i_ < s_.size() && s_[i_] == c) {
      ++i_;
      return true;
    }
    return false;
  }
  std::string_view Identifier() {
    SkipSpace();
    const size_t b = i_;
    while (i_ < s_.size() && IsIdentChar(s_[i_])) ++i_;
    return s_.substr(b, i_ - b);
  }
  template <typename T>
  bool Number(T* out) {
    SkipSpace();
    const char* first = s_.data() + i_;
    const char* last = s_.data() + s_.size();
    if (first < last && *first == '+') ++first;  // from_chars does not take '+'
    const auto r = std::from_chars(first, last, *out);
    if (r.ec != std::errc()) return false;
    i_ = static_cast<size_t>(r.ptr - s_.data());
    return true;
  }
  // "text" with the quotes; false when unterminated.
  bool Quoted(std::string* out) {
    if (!Eat('"')) return false;
    const size_t end = s_.find('"', i_);
    if (end == std::string_view::npos) return false;
    *out = std::string(s_.substr(i_, end - i_));
    i_ = end + 1;
    return true;
  }

 private:
  std::string_view s_;
  size_t i_ = 0;
};

std::string_view FirstToken(std::string_view line) {
  size_t b = 0;
  while (b < line.size() && IsSpace(line[b])) ++b;
  size_t e = b;
  while (e < line.size() && !IsSpace(line[e])) ++e;
  return line.substr(b, e - b);
}

// Whether a quoted string is still open after this line, to follow strings
// that span lines (CM_ comments).
bool TogglesQuote(std::string_view line, bool in_string) {
  for (size_t i = 0; i < line.size(); ++i) {
    if (line[i] == '\\' && in_string) {
      ++i;
      continue;
    }
    if (line[i] == '"') in_string = !in_string;
  }
  return in_string;
}

std::optional<std::string> ParseMessageLine(std::string_view line, DbcMessage* msg) {
  LineCursor c(line);
  c.Identifier();  // BO_
  uint64_t raw_id = 0;
  if (!c.Number(&raw_id) || raw_id > 0xFFFFFFFFULL) return "BO_: invalid message id";
  const std::string_view name = c.Identifier();
  if (name.empty()) return "BO_: missing message name";
  if (!c.Eat(':')) return "BO_: expected ':' after the message name";
  int dlc = 0;
  if (!c.Number(&dlc) || dlc < 0 || dlc > kFdMaxLen) return "BO_: invalid message length";
  // The transmitter node follows; it is not needed.
  msg->extended = (raw_id & kDbcExtendedFlag) != 0;
  msg->id = static_cast<uint32_t>(raw_id) & kCanEffMask;
  if (!msg->extended && msg->id > kCanSffMask)
    return "BO_: standard id " + std::to_string(msg->id) + " above 0x7FF (set bit 31 for extended ids)";
  msg->name = std::string(name);
  msg->length = dlc;
  return std::nullopt;
}

std::optional<std::string> ParseSignalLine(std::string_view line, int message_length, DbcSignal* sig) {
  LineCursor c(line);
  c.Identifier();  // SG_
  const std::string_view name = c.Identifier();
  if (name.empty()) return "SG_: missing signal name";
  sig->name = std::string(name);
  if (c.Peek() != ':') {
    const std::string_view mux = c.Identifier();  // "M", "m3", "m3M"
    if (mux.empty() || (mux[0] != 'M' && mux[0] != 'm')) return "SG_: invalid multiplexer indicator";
  }
  if (!c.Eat(':')) return "SG_: expected ':' after the signal name";
  if (!c.Number(&sig->start_bit) || !c.EatHere('|') || !c.Number(&sig->length) || !c.EatHere('@'))
    return "SG_: expected <start>|<length>@<order><sign>";
  if (c.EatHere('1')) {
    sig->little_endian = true;
  } else if (c.EatHere('0')) {
    sig->little_endian = false;
  } else {
    return "SG_: byte order must be @1 (Intel) or @0 (Motorola)";
  }
  if (c.EatHere('-')) {
    sig->is_signed = true;
  } else if (c.EatHere('+')) {
    sig->is_signed = false;
  } else {
    return "SG_: sign must be + or -";
  }
  if (sig->length < 1 || sig->length > 64) return "SG_: signal length must be 1..64";
  if (sig->start_bit < 0 || sig->start_bit >= 8 * kFdMaxLen) return "SG_: start bit out of range";
  if (!c.Eat('(') || !c.Number(&sig->factor) || !c.Eat(',') || !c.Number(&sig->offset) || !c.Eat(')'))
    return "SG_: expected (<factor>,<offset>)";
  if (!std::isfinite(sig->factor) || !std::isfinite(sig->offset)) return "SG_: factor and offset must be finite";
  double min = 0, max = 0;
  if (!c.Eat('[') || !c.Number(&min) || !c.Eat('|') || !c.Number(&max) || !c.Eat(']'))
    return "SG_: expected [<min>|<max>]";
  if (!c.Quoted(&sig->unit)) return "SG_: expected a quoted unit";
  // Receivers follow; they are not needed.
  if (!sig->FitsIn(message_length))
    return "SG_: signal " + sig->name + " does not fit in the " + std::to_string(message_length) +
           "-byte message";
  return std::nullopt;
}

}  // namespace

namespace scan_detail {

std::variant<Dbc, DbcParseError> ParseDbcText(std::string_view text) {
  Dbc dbc;
  bool in_string = false;  // inside a quoted string that started on an earlier line
  int line_no = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (end == text.size() && line.empty()) break;

    if (in_string) {
      in_string = TogglesQuote(line, true);
      continue;
    }
    const std::string_view first = FirstToken(line);
    if (first == "BO_") {
      DbcMessage msg;
      if (auto err = ParseMessageLine(line, &msg)) return DbcParseError{line_no, *err};
      dbc.messages.push_back(std::move(msg));
    } else if (first == "SG_") {
      if (dbc.messages.empty()) return DbcParseError{line_no, "SG_ outside a BO_ message"};
      DbcSignal sig;
      if (auto err = ParseSignalLine(line, dbc.messages.back().length, &sig)) return DbcParseError{line_no, *err};
      dbc.messages.back().signals.push_back(std::move(sig));
    } else {
      in_string = TogglesQuote(line, false);  // VERSION, NS_, BU_, CM_, BA_, VAL_, ...
    }
  }
  return dbc;
}

}  // namespace scan_detail

Result<Dbc> ParseDbc(std::string_view text, const std::string& file) {
  auto parsed = scan_detail::ParseDbcText(text);
  if (auto* err = std::get_if<scan_detail::DbcParseError>(&parsed)) return Error::At(file, err->line, err->what);
  return std::get<Dbc>(std::move(parsed));
}

// ---------------------------------------------------------------------------
// Position reports

PositionDecoder::PositionDecoder() = default;

PositionDecoder::PositionDecoder(uint32_t id) : id_(id), extended_(id > 0x7FF) {}

Result<PositionDecoder> PositionDecoder::FromDbc(const Dbc& dbc) {
  const DbcMessage* msg = dbc.Message("GantryPosition");
  if (!msg) return Error{"DBC has no message GantryPosition"};
  const DbcSignal* x = msg->Signal("X");
  const DbcSignal* y = msg->Signal("Y");
  if (!x || !y) return Error{"DBC message GantryPosition needs signals X and Y"};
  PositionDecoder decoder;
  decoder.id_ = msg->id;
  decoder.extended_ = msg->extended;
  decoder.x_ = *x;
  decoder.y_ = *y;
  return decoder;
}

std::optional<std::array<double, 2>> PositionDecoder::Decode(const CanFrame& frame) const {
  if (frame.error || frame.rtr || frame.id != id_ || frame.extended != extended_) return std::nullopt;
  if (x_ && y_) {
    if (!x_->FitsIn(frame.len) || !y_->FitsIn(frame.len)) return std::nullopt;
    return std::array<double, 2>{x_->Decode(frame.data, frame.len), y_->Decode(frame.data, frame.len)};
  }
  // Default layout: two int32 little-endian micrometre values.
  if (frame.len < 8) return std::nullopt;
  auto le_int32 = [&](int at) {
    const uint32_t u = static_cast<uint32_t>(frame.data[at]) | static_cast<uint32_t>(frame.data[at + 1]) << 8 |
                       static_cast<uint32_t>(frame.data[at + 2]) << 16 |
                       static_cast<uint32_t>(frame.data[at + 3]) << 24;
    return static_cast<int32_t>(u);
  };
  return std::array<double, 2>{le_int32(0) / 1000.0, le_int32(4) / 1000.0};
}

}  // namespace combwatch
