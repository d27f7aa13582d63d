// SocketCanPositions: a PositionSource over a raw CAN socket.
//
// Open(): socket(PF_CAN, SOCK_RAW, CAN_RAW), non-blocking; CAN_RAW_FILTER
// for exactly the position id and the ScanControl id (standard or extended
// as configured); CAN_RAW_ERR_FILTER = CAN_ERR_MASK when
// `receive_error_frames`; SO_TIMESTAMP and SO_RXQ_OVFL on; SO_RCVBUF when
// `receive_buffer_bytes` > 0; bind to `interface` (if_nametoindex). Errors
// name the interface and the call. Read() goes through CanReader
// (can_reader.h). Decoding: the DBC's GantryPosition / ScanControl when
// `dbc_file` is set, else the default layouts on position_id / control_id
// (0x310 / 0x311 unless configured).
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "drivers/sources.h"

namespace combwatch::drivers {

struct SocketCanOptions {
  std::string interface = "can0";
  std::string dbc_file;              // empty = default layouts
  uint32_t position_id = 0x310;      // without a DBC: the default layouts' ids (above 0x7FF: extended)
  uint32_t control_id = 0x311;
  bool receive_error_frames = true;
  int receive_buffer_bytes = 0;      // 0 = kernel default
  int max_records_per_read = 4096;

  bool IsValid(std::string* error) const;
};

// The DBC (if any) is read and checked here, so a bad file is reported
// before anything opens: file:line from ParseDbc.
Result<std::unique_ptr<PositionSource>> MakeSocketCanPositions(const SocketCanOptions& options);

}  // namespace combwatch::drivers
