// Fuzzes ParseDbc (the BO_/SG_ subset) and, when the text defines
// GantryPosition, decoding a frame with it: every parsed signal must fit its
// message, and Decode must never read past the frame.
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "core/scan/can.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto dbc = combwatch::ParseDbc(text, "fuzz.dbc");
  if (!dbc) return 0;
  for (const auto& message : dbc->messages) {
    if (message.length < 0 || message.length > 64) std::abort();
    for (const auto& signal : message.signals) {
      if (!signal.FitsIn(message.length)) std::abort();
      // The frame carries exactly the message's bytes: the signal may read all
      // of them and nothing beyond.
      combwatch::CanFrame frame;
      frame.len = static_cast<uint8_t>(message.length);
      for (int i = 0; i < message.length; ++i) frame.data[i] = static_cast<uint8_t>(0xA5 ^ i);
      (void)signal.Decode(frame.data, frame.len);
    }
  }
  const auto decoder = combwatch::PositionDecoder::FromDbc(*dbc);
  if (!decoder) return 0;
  combwatch::CanFrame frame;
  frame.id = decoder->id();
  frame.extended = decoder->extended();
  for (int len = 0; len <= 64; len += 8) {
    frame.len = static_cast<uint8_t>(len);
    frame.fd = len > 8;
    (void)decoder->Decode(frame);
  }
  return 0;
}
