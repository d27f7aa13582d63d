// The ScanControl CAN message: the gantry controller's start/stop of a scan.
//
// Default layout: id 0x311 (standard), at least 5 bytes; byte 0 the command
// (1 = start, 0 = stop, anything else is not a ScanControl), bytes 1-4 the
// scan number, unsigned 32-bit little-endian. With a DBC, the message named
// ScanControl and its signals Command and ScanNumber are used:
//
//   BO_ 785 ScanControl: 8 Gantry
//    SG_ Command : 0|8@1+ (1,0) [0|1] "" Daemon
//    SG_ ScanNumber : 8|32@1+ (1,0) [0|4294967295] "" Daemon
#pragma once

#include <cstdint>
#include <optional>

#include "core/result.h"
#include "core/scan/can.h"

namespace combwatch::drivers {

struct ScanControlCommand {
  bool start = false;  // false: stop
  int64_t scan_number = 0;
};

class ScanControlDecoder {
 public:
  ScanControlDecoder();  // the default 0x311 layout
  // The default layout on another id (an id above 0x7FF is an extended one).
  explicit ScanControlDecoder(uint32_t id);
  // The DBC's ScanControl message; the default layout when the DBC has no
  // message of that name; an error when it lacks Command or ScanNumber, or
  // a signal does not fit the message's length.
  static Result<ScanControlDecoder> FromDbc(const Dbc& dbc);
  // nullopt: not a ScanControl frame (other id, too short, unknown command).
  std::optional<ScanControlCommand> Decode(const CanFrame& frame) const;
  uint32_t id() const { return id_; }
  bool extended() const { return extended_; }

 private:
  uint32_t id_ = 0x311;
  bool extended_ = false;
  std::optional<DbcSignal> command_, scan_number_;
};

}  // namespace combwatch::drivers
