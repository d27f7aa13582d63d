// CanReader: the read loop of the SocketCAN driver over any file descriptor
// that delivers one `struct can_frame` (16 bytes) or `struct canfd_frame`
// (72 bytes) per recvmsg: a CAN_RAW socket, or in tests a
// socketpair(AF_UNIX, SOCK_SEQPACKET).
//
// ReadAvailable() drains the fd without blocking (the fd must be
// O_NONBLOCK or the call uses MSG_DONTWAIT) and, for each record:
//  - counts it in `frames` and appends its candump -l line;
//  - error frames (CAN_ERR_FLAG) count once per CAN_ERR_* class bit set in
//    errors_by_class ("tx_timeout", "lost_arbitration", "controller",
//    "protocol", "transceiver", "ack", "bus_off", "bus_error", "restarted",
//    "counter"); nothing else is done with them;
//  - a position frame becomes a PositionReport, a ScanControl frame a
//    ScanControlEvent (scan_number from the message);
//  - timestamp: SO_TIMESTAMP's cmsg when present, else the receive time on
//    CLOCK_REALTIME (socketpairs carry none);
//  - SO_RXQ_OVFL's cmsg is the kernel's cumulative drop counter for the
//    socket: its increase is added to `overflow_drops`.
// A record of a size that is neither struct is counted in errors_by_class
// ["malformed_record"] and skipped. Error only when recvmsg fails with
// something other than EAGAIN / EINTR (ENETDOWN: the interface went down).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/result.h"
#include "core/scan/can.h"
#include "drivers/socketcan/scan_control.h"
#include "drivers/sources.h"

namespace combwatch::drivers {

class CanReader {
 public:
  // Does not own `fd`. `interface` names the bus in candump lines.
  CanReader(int fd, PositionDecoder positions, ScanControlDecoder control, std::string interface = "can0");
  Status ReadAvailable(PositionBatch* batch, CanStats* stats);
  // Records read per ReadAvailable at most, so one busy bus cannot starve the main loop.
  void set_max_records_per_call(int n) { max_records_per_call_ = n; }

 private:
  int fd_;
  PositionDecoder positions_;
  ScanControlDecoder control_;
  std::string interface_;
  int max_records_per_call_ = 4096;
  uint32_t last_overflow_counter_ = 0;
  bool have_overflow_counter_ = false;
};

}  // namespace combwatch::drivers
