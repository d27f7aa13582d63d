#include "drivers/socketcan/socketcan_positions.h"

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "drivers/socketcan/can_reader.h"

namespace combwatch::drivers {

bool SocketCanOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = "socketcan: " + what;
    return false;
  };
  if (interface.empty()) return fail("interface is empty");
  if (interface.size() >= IFNAMSIZ) return fail("interface name '" + interface + "' is longer than IFNAMSIZ-1");
  if (receive_buffer_bytes < 0) return fail("receive_buffer_bytes must not be negative");
  if (max_records_per_read < 1) return fail("max_records_per_read must be at least 1");
  if (position_id > 0x1FFFFFFF || control_id > 0x1FFFFFFF) return fail("a CAN id must be in 0..0x1FFFFFFF");
  return true;
}

namespace {

class SocketCanPositions : public PositionSource {
 public:
  SocketCanPositions(SocketCanOptions options, PositionDecoder positions, ScanControlDecoder control)
      : options_(std::move(options)), positions_(std::move(positions)), control_(std::move(control)) {}
  ~SocketCanPositions() override { Close(); }

  std::string Name() const override { return "socketcan"; }

  Status Open() override {
    Close();
    const std::string where = "socketcan " + options_.interface + ": ";
    auto fail = [&](const char* call) {
      const int err = errno;
      Close();
      return Error{where + call + ": " + std::strerror(err)};
    };
    fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
    if (fd_ < 0) return fail("socket(PF_CAN, SOCK_RAW, CAN_RAW)");
    auto filter_id = [](uint32_t id, bool extended) {
      can_filter f{};
      f.can_id = extended ? (id | CAN_EFF_FLAG) : id;
      // Match the id, the EFF flag and RTR (data frames only).
      f.can_mask = (extended ? CAN_EFF_MASK : CAN_SFF_MASK) | CAN_EFF_FLAG | CAN_RTR_FLAG;
      return f;
    };
    const can_filter filters[2] = {filter_id(positions_.id(), positions_.extended()),
                                   filter_id(control_.id(), control_.extended())};
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, filters, sizeof filters) < 0)
      return fail("setsockopt(CAN_RAW_FILTER)");
    const can_err_mask_t err_mask = options_.receive_error_frames ? CAN_ERR_MASK : 0;
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) < 0)
      return fail("setsockopt(CAN_RAW_ERR_FILTER)");
    const int on = 1;
    if (::setsockopt(fd_, SOL_SOCKET, SO_TIMESTAMP, &on, sizeof on) < 0) return fail("setsockopt(SO_TIMESTAMP)");
    if (::setsockopt(fd_, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof on) < 0) return fail("setsockopt(SO_RXQ_OVFL)");
    if (options_.receive_buffer_bytes > 0 &&
        ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &options_.receive_buffer_bytes, sizeof(int)) < 0)
      return fail("setsockopt(SO_RCVBUF)");
    const unsigned index = ::if_nametoindex(options_.interface.c_str());
    if (index == 0) return fail("if_nametoindex");
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = static_cast<int>(index);
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) return fail("bind");
    reader_.emplace(fd_, positions_, control_, options_.interface);
    reader_->set_max_records_per_call(options_.max_records_per_read);
    return Status::Ok();
  }

  void Close() override {
    reader_.reset();
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

  int Fd() const override { return fd_; }

  Status Read(PositionBatch* batch) override {
    if (!reader_) return Error{"socketcan " + options_.interface + ": Read before Open"};
    return reader_->ReadAvailable(batch, &stats_);
  }

  CanStats Stats() const override { return stats_; }

 private:
  SocketCanOptions options_;
  PositionDecoder positions_;
  ScanControlDecoder control_;
  int fd_ = -1;
  std::optional<CanReader> reader_;
  CanStats stats_;
};

}  // namespace

Result<std::unique_ptr<PositionSource>> MakeSocketCanPositions(const SocketCanOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) return Error{error};
  PositionDecoder positions(options.position_id);
  ScanControlDecoder control(options.control_id);
  if (!options.dbc_file.empty()) {
    std::ifstream in(options.dbc_file, std::ios::binary);
    if (!in) return Error::At(options.dbc_file, 0, std::string("cannot open: ") + std::strerror(errno));
    std::ostringstream text;
    text << in.rdbuf();
    auto dbc = ParseDbc(text.str(), options.dbc_file);
    if (!dbc) return dbc.error();
    auto p = PositionDecoder::FromDbc(*dbc);
    if (!p) return Error::At(options.dbc_file, 0, p.error().message);
    auto c = ScanControlDecoder::FromDbc(*dbc);
    if (!c) return Error::At(options.dbc_file, 0, c.error().message);
    positions = *p;
    control = *c;
  }
  if (positions.id() == control.id() && positions.extended() == control.extended())
    return Error{"socketcan: the position and ScanControl messages share id " + std::to_string(positions.id())};
  return std::unique_ptr<PositionSource>(
      std::make_unique<SocketCanPositions>(options, std::move(positions), std::move(control)));
}

}  // namespace combwatch::drivers
