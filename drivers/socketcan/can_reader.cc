#include "drivers/socketcan/can_reader.h"

#include <linux/can.h>
#include <linux/can/error.h>
#include <sys/socket.h>
#include <sys/time.h>

#include <cerrno>
#include <cstring>
#include <ctime>

#include "core/clock.h"

namespace combwatch::drivers {
namespace {

// The class table lives in core (the scan format counts error frames too);
// its numbers must be the kernel's.
static_assert(CAN_ERR_TX_TIMEOUT == 0x001 && CAN_ERR_LOSTARB == 0x002 && CAN_ERR_CRTL == 0x004 &&
              CAN_ERR_PROT == 0x008 && CAN_ERR_TRX == 0x010 && CAN_ERR_ACK == 0x020 && CAN_ERR_BUSOFF == 0x040 &&
              CAN_ERR_BUSERROR == 0x080 && CAN_ERR_RESTARTED == 0x100);

}  // namespace

CanReader::CanReader(int fd, PositionDecoder positions, ScanControlDecoder control, std::string interface)
    : fd_(fd), positions_(std::move(positions)), control_(std::move(control)), interface_(std::move(interface)) {}

Status CanReader::ReadAvailable(PositionBatch* batch, CanStats* stats) {
  for (int n = 0; n < max_records_per_call_; ++n) {
    // A canfd_frame plus one byte, so a longer record shows as truncated.
    alignas(canfd_frame) uint8_t record[sizeof(canfd_frame) + 1];
    alignas(cmsghdr) uint8_t control[CMSG_SPACE(sizeof(timeval)) + CMSG_SPACE(sizeof(uint32_t)) + 64];
    iovec iov{record, sizeof record};
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof control;
    const ssize_t got = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
    if (got < 0) {
      if (errno == EAGAIN || errno == EWOULDBLOCK) return Status::Ok();
      if (errno == EINTR) continue;
      return Error{interface_ + ": recvmsg: " + std::strerror(errno)};
    }
    if (got == 0) return Status::Ok();  // a closed peer (socketpair) or an empty datagram

    int64_t timestamp_ns = 0;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level != SOL_SOCKET) continue;
      if (c->cmsg_type == SO_TIMESTAMP && c->cmsg_len >= CMSG_LEN(sizeof(timeval))) {
        timeval tv{};
        std::memcpy(&tv, CMSG_DATA(c), sizeof tv);
        timestamp_ns = static_cast<int64_t>(tv.tv_sec) * 1000000000 + static_cast<int64_t>(tv.tv_usec) * 1000;
      } else if (c->cmsg_type == SO_RXQ_OVFL && c->cmsg_len >= CMSG_LEN(sizeof(uint32_t))) {
        uint32_t counter = 0;
        std::memcpy(&counter, CMSG_DATA(c), sizeof counter);
        // The kernel's counter is cumulative for the socket (and wraps).
        if (have_overflow_counter_) stats->overflow_drops += static_cast<uint32_t>(counter - last_overflow_counter_);
        else stats->overflow_drops += counter;
        last_overflow_counter_ = counter;
        have_overflow_counter_ = true;
      }
    }
    if (timestamp_ns == 0) timestamp_ns = RealtimeNowNs();

    const size_t size = static_cast<size_t>(got);
    if ((msg.msg_flags & MSG_TRUNC) || (size != CAN_MTU && size != CANFD_MTU)) {
      ++stats->errors_by_class["malformed_record"];
      continue;
    }
    canfd_frame raw{};
    std::memcpy(&raw, record, size);
    CanFrame frame;
    frame.timestamp_ns = timestamp_ns;
    frame.fd = size == CANFD_MTU;
    frame.error = (raw.can_id & CAN_ERR_FLAG) != 0;
    frame.rtr = !frame.error && (raw.can_id & CAN_RTR_FLAG) != 0;
    frame.extended = !frame.error && (raw.can_id & CAN_EFF_FLAG) != 0;
    frame.id = frame.error ? (raw.can_id & CAN_ERR_MASK) : frame.extended ? (raw.can_id & CAN_EFF_MASK)
                                                                           : (raw.can_id & CAN_SFF_MASK);
    const int max_len = frame.fd ? CANFD_MAX_DLEN : CAN_MAX_DLEN;
    frame.len = static_cast<uint8_t>(raw.len > max_len ? max_len : raw.len);
    if (frame.fd) frame.fd_flags = raw.flags & 0x0F;
    if (!frame.rtr) std::memcpy(frame.data, raw.data, frame.len);

    ++stats->frames;
    batch->candump_lines.push_back(FormatCandumpLine(frame, interface_));
    if (frame.error) {
      for (const auto& name : CanErrorClasses(frame.id)) ++stats->errors_by_class[name];
      batch->can_errors.push_back(CanErrorEvent{timestamp_ns, frame.id});
      continue;
    }
    if (auto p = positions_.Decode(frame)) {
      batch->reports.push_back(PositionReport{timestamp_ns, (*p)[0], (*p)[1]});
      ++stats->position_reports;
    } else if (auto c = control_.Decode(frame)) {
      ScanControlEvent e;
      e.kind = c->start ? ScanControlEvent::Kind::kStart : ScanControlEvent::Kind::kStop;
      e.timestamp_ns = timestamp_ns;
      e.scan_number = c->scan_number;
      e.report_index = batch->reports.size();
      e.line_index = batch->candump_lines.size();
      batch->control.push_back(std::move(e));
      ++stats->control_messages;
    }
  }
  return Status::Ok();
}

}  // namespace combwatch::drivers
