// CAN position reports: candump -l log lines, the default 0x310 layout and a
// DBC subset (SCAN_FORMAT.md, "can.log").
//
// The default layout: id 0x310, 8 bytes, bytes 0-3 x and bytes 4-7 y, each a
// signed 32-bit little-endian integer in micrometres. With a DBC, the message
// named GantryPosition and its signals X and Y (physical unit mm) are used.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/result.h"

namespace combwatch {

// One classic or FD CAN frame as a value, independent of any socket API.
struct CanFrame {
  int64_t timestamp_ns = 0;
  uint32_t id = 0;        // 11- or 29-bit identifier, without flag bits
  bool extended = false;  // 29-bit id
  bool rtr = false;
  bool error = false;     // CAN_ERR_FLAG: id holds the error class bits (extended is then false)
  uint8_t len = 0;
  uint8_t data[64] = {};
  // Added after the original fields so positional initialisers keep working.
  bool fd = false;        // CAN FD frame ("ID##F<data>"); implied when len > 8
  uint8_t fd_flags = 0;   // the FD flag nibble (BRS = 1, ESI = 2)
};

// Parses one `candump -l` line: "(1723716000.123456) can0 310#E8030000D0070000".
// Also accepts the FD form "ID##F<data>" and "ID#R". Timestamps are converted
// exactly (integer arithmetic) to nanoseconds.
Result<CanFrame> ParseCandumpLine(std::string_view line);
// The inverse, for the recorder.
std::string FormatCandumpLine(const CanFrame& frame, std::string_view interface = "can0");
// The line with its timestamp moved by delta_ns and the rest kept byte for
// byte (microseconds, as candump -l writes them); nullopt when the line has
// no valid "(seconds.fraction)" to move or the result would be negative.
std::optional<std::string> ShiftCandumpTimestamp(std::string_view line, int64_t delta_ns);

// The classes of a CAN error frame (CAN_ERR_FLAG set): one bit each in the
// id, as linux/can/error.h numbers them. Names are the metric label values:
// "tx_timeout", "lost_arbitration", "controller", "protocol", "transceiver",
// "ack", "bus_off", "bus_error", "restarted", "counter".
std::vector<std::string> CanErrorClasses(uint32_t error_class_bits);  // {"unspecified"} when no bit is known
std::optional<uint32_t> CanErrorClassBit(std::string_view name);
// Every class a CAN position source counts: the ten above, "unspecified",
// "rx_overflow" (the kernel's receive queue dropped frames) and
// "malformed_record" (a candump line that does not parse). The metric's
// known label set, exported at 0 from the start.
const std::vector<std::string>& CanErrorClassLabels();

struct DbcSignal {
  std::string name;
  int start_bit = 0;
  int length = 0;
  bool little_endian = true;  // @1 Intel, @0 Motorola
  bool is_signed = false;
  double factor = 1;
  double offset = 0;
  std::string unit;

  // factor * raw + offset; bits beyond `len` bytes read as 0 (check FitsIn first).
  double Decode(const uint8_t* data, int len) const;
  // True when every bit of the signal lies within the first `len` bytes.
  bool FitsIn(int len) const;
};

struct DbcMessage {
  uint32_t id = 0;  // without the extended flag
  bool extended = false;
  std::string name;
  int length = 0;
  std::vector<DbcSignal> signals;
  const DbcSignal* Signal(std::string_view name) const;
};

struct Dbc {
  std::vector<DbcMessage> messages;
  const DbcMessage* Message(std::string_view name) const;
};

// Parses the BO_/SG_ subset; other lines are ignored. `file` names the source in errors.
Result<Dbc> ParseDbc(std::string_view text, const std::string& file = "gantry.dbc");

// Decodes frames into positions (x_mm, y_mm).
class PositionDecoder {
 public:
  PositionDecoder();                  // default 0x310 layout
  // The default layout on another id (an id above 0x7FF is an extended one).
  explicit PositionDecoder(uint32_t id);
  static Result<PositionDecoder> FromDbc(const Dbc& dbc);  // needs GantryPosition with X and Y
  // Position in mm if this frame is a position report, nullopt otherwise.
  std::optional<std::array<double, 2>> Decode(const CanFrame& frame) const;
  uint32_t id() const { return id_; }
  bool extended() const { return extended_; }

 private:
  uint32_t id_ = 0x310;
  bool extended_ = false;
  std::optional<DbcSignal> x_, y_;
};

}  // namespace combwatch
