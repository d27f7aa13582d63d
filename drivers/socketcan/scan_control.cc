#include "drivers/socketcan/scan_control.h"

#include <cmath>

namespace combwatch::drivers {

ScanControlDecoder::ScanControlDecoder() = default;

ScanControlDecoder::ScanControlDecoder(uint32_t id) : id_(id), extended_(id > 0x7FF) {}

Result<ScanControlDecoder> ScanControlDecoder::FromDbc(const Dbc& dbc) {
  ScanControlDecoder decoder;
  const DbcMessage* msg = dbc.Message("ScanControl");
  if (!msg) return decoder;  // the default 0x311 layout
  const DbcSignal* command = msg->Signal("Command");
  const DbcSignal* number = msg->Signal("ScanNumber");
  if (!command || !number) return Error{"DBC message ScanControl needs signals Command and ScanNumber"};
  if (msg->length > 0 && (!command->FitsIn(msg->length) || !number->FitsIn(msg->length)))
    return Error{"DBC message ScanControl: a signal does not fit its " + std::to_string(msg->length) + " bytes"};
  decoder.id_ = msg->id;
  decoder.extended_ = msg->extended;
  decoder.command_ = *command;
  decoder.scan_number_ = *number;
  return decoder;
}

std::optional<ScanControlCommand> ScanControlDecoder::Decode(const CanFrame& frame) const {
  if (frame.error || frame.rtr || frame.id != id_ || frame.extended != extended_) return std::nullopt;
  double command = 0;
  int64_t number = 0;
  if (command_ && scan_number_) {
    if (!command_->FitsIn(frame.len) || !scan_number_->FitsIn(frame.len)) return std::nullopt;
    command = command_->Decode(frame.data, frame.len);
    const double n = scan_number_->Decode(frame.data, frame.len);
    if (!std::isfinite(n)) return std::nullopt;
    number = static_cast<int64_t>(std::llround(n));
  } else {
    if (frame.len < 5) return std::nullopt;
    command = frame.data[0];
    number = static_cast<int64_t>(static_cast<uint32_t>(frame.data[1]) | static_cast<uint32_t>(frame.data[2]) << 8 |
                                  static_cast<uint32_t>(frame.data[3]) << 16 |
                                  static_cast<uint32_t>(frame.data[4]) << 24);
  }
  if (command == 1) return ScanControlCommand{true, number};
  if (command == 0) return ScanControlCommand{false, number};
  return std::nullopt;
}

}  // namespace combwatch::drivers
