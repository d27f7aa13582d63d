// Fuzzes ParseCandumpLine with one line per input. A parsed frame must
// respect the CanFrame invariants (ids within their masks, len within 8 or
// 64) and survive FormatCandumpLine -> ParseCandumpLine unchanged; a line the
// recorder moves to another time (ShiftCandumpTimestamp, after a clock
// step) parses to the same frame at the moved time.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string_view>

#include "core/scan/can.h"

namespace {

void Fail(const char* what, std::string_view line) {
  std::fprintf(stderr, "fuzz_candump: %s for line \"%.*s\"\n", what, static_cast<int>(line.size()), line.data());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view line(reinterpret_cast<const char*>(data), size);
  const auto frame = combwatch::ParseCandumpLine(line);
  if (!frame) {
    if (frame.error().message.empty()) Fail("empty error message", line);
    return 0;
  }
  if (frame->extended && frame->id > 0x1FFFFFFFU) Fail("extended id above 29 bits", line);
  if (!frame->extended && !frame->error && frame->id > 0x7FFU) Fail("standard id above 0x7FF", line);
  if (frame->len > (frame->fd ? 64 : 8)) Fail("len above the frame kind's maximum", line);

  // The recorder writes what the reader parsed; the round trip keeps the frame
  // (the timestamp to microseconds, as candump -l prints it).
  const std::string formatted = combwatch::FormatCandumpLine(*frame);
  const auto again = combwatch::ParseCandumpLine(formatted);
  if (!again) Fail("formatted frame does not parse", line);
  if (again->id != frame->id || again->extended != frame->extended || again->error != frame->error ||
      again->rtr != frame->rtr || again->len != frame->len ||
      again->timestamp_ns / 1000 != frame->timestamp_ns / 1000)
    Fail("round trip changed the frame", line);
  if (!frame->rtr && std::memcmp(again->data, frame->data, frame->len) != 0) Fail("round trip changed the data", line);

  // The delta comes from the input too, so that both directions and both
  // ends of the range get tried.
  int64_t delta = 0;
  for (size_t i = 0; i < size && i < 8; ++i) delta = delta * 131 + data[i];
  delta %= 100'000'000'000'000LL;  // +-27 h
  const auto shifted = combwatch::ShiftCandumpTimestamp(line, delta);
  const bool representable = (delta <= 0 || frame->timestamp_ns <= INT64_MAX - delta) && frame->timestamp_ns + delta >= 0;
  if (shifted.has_value() != representable) Fail("shift refused a representable time (or took one that is not)", line);
  if (shifted) {
    const auto moved = combwatch::ParseCandumpLine(*shifted);
    if (!moved) Fail("shifted line does not parse", line);
    const int64_t want = frame->timestamp_ns + delta;
    if (moved->timestamp_ns != want - want % 1000) Fail("shift moved the time by something else", line);
    if (moved->id != frame->id || moved->len != frame->len || moved->error != frame->error || moved->rtr != frame->rtr)
      Fail("shift changed the frame", line);
  }
  return 0;
}
