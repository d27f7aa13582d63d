#include "core/scan/can.h"

#include <gtest/gtest.h>

#include <climits>

#include <string>
#include <vector>

namespace combwatch {
namespace {

CanFrame Parse(const std::string& line) {
  auto r = ParseCandumpLine(line);
  EXPECT_TRUE(r.ok()) << line << ": " << (r.ok() ? "" : r.error().message);
  return r.ok() ? *r : CanFrame{};
}

CanFrame DataFrame(uint32_t id, std::vector<uint8_t> bytes, bool extended = false) {
  CanFrame f;
  f.id = id;
  f.extended = extended;
  f.len = static_cast<uint8_t>(bytes.size());
  for (size_t i = 0; i < bytes.size(); ++i) f.data[i] = bytes[i];
  return f;
}

// ---------------------------------------------------------------------------
// candump lines

TEST(CanParse, ClassicStandardFrame) {
  const CanFrame f = Parse("(1723716000.123456) can0 310#E8030000D0070000");
  EXPECT_EQ(f.timestamp_ns, 1723716000123456000LL);
  EXPECT_EQ(f.id, 0x310u);
  EXPECT_FALSE(f.extended);
  EXPECT_FALSE(f.rtr);
  EXPECT_FALSE(f.error);
  EXPECT_FALSE(f.fd);
  ASSERT_EQ(f.len, 8);
  const uint8_t expected[8] = {0xE8, 0x03, 0x00, 0x00, 0xD0, 0x07, 0x00, 0x00};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(f.data[i], expected[i]) << i;
}

TEST(CanParse, TimestampFractionIsExactForAnyDigitCount) {
  EXPECT_EQ(Parse("(5.1) can0 123#").timestamp_ns, 5100000000LL);
  EXPECT_EQ(Parse("(5.12) can0 123#").timestamp_ns, 5120000000LL);
  EXPECT_EQ(Parse("(5.123456789) can0 123#").timestamp_ns, 5123456789LL);
  EXPECT_EQ(Parse("(0.000000001) can0 123#").timestamp_ns, 1LL);
  // A double would round this one.
  EXPECT_EQ(Parse("(1723716000.999999999) can0 123#").timestamp_ns, 1723716000999999999LL);
  EXPECT_FALSE(ParseCandumpLine("(5.1234567890) can0 123#").ok());  // 10 digits
  EXPECT_FALSE(ParseCandumpLine("(5) can0 123#").ok());
  EXPECT_FALSE(ParseCandumpLine("(5.) can0 123#").ok());
  EXPECT_FALSE(ParseCandumpLine("(-5.0) can0 123#").ok());
  EXPECT_FALSE(ParseCandumpLine("(99999999999.0) can0 123#").ok());  // beyond int64 ns
}

TEST(CanParse, ExtendedRemoteAndEmptyFrames) {
  CanFrame f = Parse("(1.000000) can0 12345678#01");
  EXPECT_TRUE(f.extended);
  EXPECT_EQ(f.id, 0x12345678u);
  EXPECT_EQ(f.len, 1);
  EXPECT_EQ(f.data[0], 0x01);

  f = Parse("(1.000000) can0 1FFFFFFF#");
  EXPECT_TRUE(f.extended);
  EXPECT_EQ(f.id, 0x1FFFFFFFu);
  EXPECT_EQ(f.len, 0);

  f = Parse("(1.000000) vcan0 123#R");
  EXPECT_TRUE(f.rtr);
  EXPECT_EQ(f.len, 0);
  f = Parse("(1.000000) can0 123#R4");
  EXPECT_TRUE(f.rtr);
  EXPECT_EQ(f.len, 4);
  EXPECT_FALSE(ParseCandumpLine("(1.000000) can0 123#R9").ok());
  EXPECT_FALSE(ParseCandumpLine("(1.000000) can0 123#R44").ok());

  // Lower-case hex, a trailing "\r" and a candump -x direction marker.
  f = Parse("(1.000000) can0 7ff#deadbeef\r");
  EXPECT_EQ(f.id, 0x7FFu);
  EXPECT_EQ(f.len, 4);
  EXPECT_EQ(f.data[3], 0xEF);
  EXPECT_EQ(Parse("(1.000000) can0 123#00 R").len, 1);
}

TEST(CanParse, FdFrames) {
  const CanFrame f = Parse("(2.5) can1 123##1" + std::string("00112233445566778899AABB"));
  EXPECT_TRUE(f.fd);
  EXPECT_EQ(f.fd_flags, 1);
  EXPECT_EQ(f.len, 12);
  EXPECT_EQ(f.data[11], 0xBB);
  EXPECT_EQ(f.timestamp_ns, 2500000000LL);

  const std::string hex64(128, 'A');
  EXPECT_EQ(Parse("(1.0) can0 123##0" + hex64).len, 64);
  EXPECT_FALSE(ParseCandumpLine("(1.0) can0 123##0" + hex64 + "AA").ok());  // 65 bytes
  EXPECT_FALSE(ParseCandumpLine("(1.0) can0 123##").ok());                 // no flag nibble
  EXPECT_FALSE(ParseCandumpLine("(1.0) can0 123##0ABC").ok());             // odd
}

TEST(CanParse, ErrorFrames) {
  const CanFrame f = Parse("(1.000000) can0 20000004#0004000000000000");
  EXPECT_TRUE(f.error);
  EXPECT_FALSE(f.extended);
  EXPECT_EQ(f.id, 0x4u);  // error class bits without CAN_ERR_FLAG
  EXPECT_EQ(f.len, 8);
  EXPECT_EQ(f.data[1], 0x04);
}

TEST(CanParse, RejectsMalformedLines) {
  const std::vector<std::string> bad = {
      "",
      "garbage",
      "1.000000 can0 123#00",           // no parentheses
      "(1.000000 can0 123#00",          // unterminated
      "(1.000000)can0 123#00",          // no space
      "(1.000000) can0",                // no frame
      "(1.000000) can0 12300",          // no '#'
      "(1.000000) can0 123#123",        // odd hex length
      "(1.000000) can0 123#0011223344556677889",
      "(1.000000) can0 123#001122334455667788",  // 9 bytes classic
      "(1.000000) can0 1234#00",        // 4-digit id
      "(1.000000) can0 12#00",          // 2-digit id
      "(1.000000) can0 12G#00",         // non-hex id
      "(1.000000) can0 800#00",         // standard id above 0x7FF
      "(1.000000) can0 40000000#00",    // RTR flag bit inside the id
      "(1.000000) can0 123#0G",         // non-hex data
      "(1.000000) can0 123#00 extra",   // trailing text
      "(1.000000) can0 123#00 R extra",
      "(1.0x0000) can0 123#00",         // non-digit fraction
  };
  for (const auto& line : bad) {
    auto r = ParseCandumpLine(line);
    EXPECT_FALSE(r.ok()) << "accepted: " << line;
    if (!r.ok()) {
      EXPECT_FALSE(r.error().message.empty());
    }
  }
}

TEST(CanFormat, WritesCandumpLogFormat) {
  CanFrame f = DataFrame(0x310, {0xE8, 0x03, 0x00, 0x00, 0xD0, 0x07, 0x00, 0x00});
  f.timestamp_ns = 1723716000123456000LL;
  EXPECT_EQ(FormatCandumpLine(f), "(1723716000.123456) can0 310#E8030000D0070000");

  CanFrame e = DataFrame(0x4, {0, 4, 0, 0, 0, 0, 0, 0});
  e.error = true;
  e.timestamp_ns = 5;  // sub-microsecond part is dropped, as candump does
  EXPECT_EQ(FormatCandumpLine(e, "vcan1"), "(0000000000.000000) vcan1 20000004#0004000000000000");

  CanFrame r;
  r.id = 0x123;
  r.rtr = true;
  r.len = 2;
  EXPECT_EQ(FormatCandumpLine(r), "(0000000000.000000) can0 123#R2");

  CanFrame x = DataFrame(0x1ABCDEF, {0x01}, /*extended=*/true);
  EXPECT_EQ(FormatCandumpLine(x), "(0000000000.000000) can0 01ABCDEF#01");
}

TEST(CanFormat, RoundTripsMicrosecondTimestamps) {
  std::vector<CanFrame> frames;
  frames.push_back(DataFrame(0x310, {1, 2, 3, 4, 5, 6, 7, 8}));
  frames.push_back(DataFrame(0x1FFFFFFF, {0xFF}, true));
  frames.push_back(DataFrame(0x000, {}));
  CanFrame rtr;
  rtr.id = 0x7FF;
  rtr.rtr = true;
  rtr.len = 8;
  frames.push_back(rtr);
  CanFrame fd = DataFrame(0x123, std::vector<uint8_t>(48, 0x5A));
  fd.fd = true;
  fd.fd_flags = 3;
  frames.push_back(fd);
  CanFrame err = DataFrame(0x40, {0, 0, 0, 0, 0, 0, 0, 0x10});
  err.error = true;
  frames.push_back(err);

  int64_t t = 1723716000000000000LL;
  for (auto& f : frames) {
    f.timestamp_ns = t;
    t += 1234567000;  // whole microseconds
    const std::string line = FormatCandumpLine(f);
    auto back = ParseCandumpLine(line);
    ASSERT_TRUE(back.ok()) << line << ": " << back.error().message;
    EXPECT_EQ(back->timestamp_ns, f.timestamp_ns) << line;
    EXPECT_EQ(back->id, f.id) << line;
    EXPECT_EQ(back->extended, f.extended) << line;
    EXPECT_EQ(back->rtr, f.rtr) << line;
    EXPECT_EQ(back->error, f.error) << line;
    EXPECT_EQ(back->fd, f.fd) << line;
    EXPECT_EQ(back->fd_flags, f.fd_flags) << line;
    ASSERT_EQ(back->len, f.len) << line;
    if (!f.rtr) {
      for (int i = 0; i < f.len; ++i) EXPECT_EQ(back->data[i], f.data[i]) << line << " byte " << i;
    }
  }
}

// ---------------------------------------------------------------------------
// DBC

constexpr const char* kDbc = R"(VERSION ""

NS_ :
	NS_DESC_
	CM_
	BA_DEF_

BS_:

BU_: Gantry Combwatch

BO_ 784 GantryPosition: 8 Gantry
 SG_ X : 0|32@1- (0.001,0) [-1000|1000] "mm" Combwatch
 SG_ Y : 32|32@1- (0.001,0) [-1000|1000] "mm" Combwatch

BO_ 2147484417 Status: 8 Gantry
 SG_ Mode M : 7|4@0+ (1,0) [0|15] "" Combwatch
 SG_ Temp m1 : 3|12@0- (0.5,10) [0|0] "degC" Combwatch
 SG_ Raw : 4|12@1- (0.25,-1) [0|0] "" Combwatch,Gantry

BO_TX_BU_ 784 : Gantry;
CM_ SG_ 784 X "Gantry x position, a comment
BO_ 1 NotAMessage: 8 X
spanning lines";
BA_DEF_ BO_ "GenMsgCycleTime" INT 0 10000;
VAL_ 2147484417 Mode 0 "Idle" 1 "Run" ;
)";

TEST(DbcParse, ReadsMessagesAndSignalsAndIgnoresTheRest) {
  auto dbc = ParseDbc(kDbc);
  ASSERT_TRUE(dbc.ok()) << dbc.error().message;
  ASSERT_EQ(dbc->messages.size(), 2u);  // the BO_ inside the comment is not a message

  const DbcMessage* pos = dbc->Message("GantryPosition");
  ASSERT_NE(pos, nullptr);
  EXPECT_EQ(pos->id, 784u);
  EXPECT_FALSE(pos->extended);
  EXPECT_EQ(pos->length, 8);
  ASSERT_EQ(pos->signals.size(), 2u);
  const DbcSignal* y = pos->Signal("Y");
  ASSERT_NE(y, nullptr);
  EXPECT_EQ(y->start_bit, 32);
  EXPECT_EQ(y->length, 32);
  EXPECT_TRUE(y->little_endian);
  EXPECT_TRUE(y->is_signed);
  EXPECT_DOUBLE_EQ(y->factor, 0.001);
  EXPECT_DOUBLE_EQ(y->offset, 0.0);
  EXPECT_EQ(y->unit, "mm");

  const DbcMessage* status = dbc->Message("Status");
  ASSERT_NE(status, nullptr);
  EXPECT_TRUE(status->extended);  // bit 31 of 2147484417 = 0x80000301
  EXPECT_EQ(status->id, 0x301u);
  const DbcSignal* temp = status->Signal("Temp");
  ASSERT_NE(temp, nullptr);
  EXPECT_FALSE(temp->little_endian);
  EXPECT_TRUE(temp->is_signed);
  EXPECT_DOUBLE_EQ(temp->factor, 0.5);
  EXPECT_DOUBLE_EQ(temp->offset, 10.0);
  EXPECT_EQ(temp->unit, "degC");
  EXPECT_EQ(status->Signal("Nope"), nullptr);
  EXPECT_EQ(dbc->Message("NotAMessage"), nullptr);

  // The same file with Windows line endings.
  std::string crlf;
  for (const char* c = kDbc; *c; ++c) {
    if (*c == '\n') crlf += '\r';
    crlf += *c;
  }
  auto dbc_crlf = ParseDbc(crlf);
  ASSERT_TRUE(dbc_crlf.ok()) << dbc_crlf.error().message;
  ASSERT_EQ(dbc_crlf->messages.size(), 2u);
  ASSERT_NE(dbc_crlf->Message("Status"), nullptr);
  EXPECT_EQ(dbc_crlf->Message("Status")->Signal("Temp")->unit, "degC");
}

TEST(DbcParse, ErrorsNameFileAndLine) {
  struct Case {
    std::string text;
    std::string where;
  };
  const std::vector<Case> cases = {
      {"VERSION \"\"\n SG_ X : 0|8@1+ (1,0) [0|0] \"\" N\n", "my.dbc:2:"},
      {"BO_ 784 P: 8 N\n SG_ X : 0|8@2+ (1,0) [0|0] \"\" N\n", "my.dbc:2:"},
      {"BO_ 784 P: 8 N\n SG_ X : 0|8@1* (1,0) [0|0] \"\" N\n", "my.dbc:2:"},
      {"BO_ 784 P: 8 N\n SG_ X : 0|8@1+ (1;0) [0|0] \"\" N\n", "my.dbc:2:"},
      {"BO_ 784 P: 8 N\n SG_ X : 0|8@1+ (1,0) [0|0] \"unterminated N\n", "my.dbc:2:"},
      {"BO_ 784 P: 8 N\n SG_ X : 0|0@1+ (1,0) [0|0] \"\" N\n", "my.dbc:2:"},
      {"BO_ 784 P: 8 N\n SG_ X : 60|8@1+ (1,0) [0|0] \"\" N\n", "my.dbc:2:"},  // beyond 8 bytes
      {"\n\nBO_ 4000 P: 8 N\n", "my.dbc:3:"},   // standard id above 0x7FF
      {"BO_ x P: 8 N\n", "my.dbc:1:"},
      {"BO_ 784 P 8 N\n", "my.dbc:1:"},
      {"BO_ 784 P: 99 N\n", "my.dbc:1:"},
  };
  for (const auto& c : cases) {
    auto r = ParseDbc(c.text, "my.dbc");
    ASSERT_FALSE(r.ok()) << c.text;
    EXPECT_EQ(r.error().message.rfind(c.where, 0), 0u) << r.error().message;
  }
}

TEST(DbcSignalDecode, IntelWithSignFactorAndOffset) {
  DbcSignal s;
  s.start_bit = 4;
  s.length = 12;
  s.little_endian = true;
  s.factor = 0.25;
  s.offset = -1;
  const uint8_t data[2] = {0xAB, 0xCD};
  // LE word 0xCDAB >> 4 = 0xCDA = 3290.
  s.is_signed = false;
  EXPECT_DOUBLE_EQ(s.Decode(data, 2), 0.25 * 3290 - 1);
  // Bit 11 set: 3290 - 4096 = -806.
  s.is_signed = true;
  EXPECT_DOUBLE_EQ(s.Decode(data, 2), 0.25 * -806 - 1);

  // Across three bytes: bits 10..21 of 0x2A5C00 = 0xA97 = 2711.
  DbcSignal w;
  w.start_bit = 10;
  w.length = 12;
  const uint8_t three[3] = {0x00, 0x5C, 0x2A};
  EXPECT_DOUBLE_EQ(w.Decode(three, 3), 2711);

  // Full 64-bit signed.
  DbcSignal all;
  all.start_bit = 0;
  all.length = 64;
  all.is_signed = true;
  const uint8_t ones[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF};
  EXPECT_DOUBLE_EQ(all.Decode(ones, 8), -1);
}

TEST(DbcSignalDecode, MotorolaSawtoothStartBit) {
  const uint8_t data[3] = {0xAB, 0xCD, 0x00};
  // Start bit 3 (MSB): bits 3..0 of byte 0 (0xB) then byte 1 (0xCD): 0xBCD = 3021.
  DbcSignal s;
  s.start_bit = 3;
  s.length = 12;
  s.little_endian = false;
  s.factor = 0.5;
  s.offset = 10;
  s.is_signed = false;
  EXPECT_DOUBLE_EQ(s.Decode(data, 3), 0.5 * 3021 + 10);
  s.is_signed = true;  // 3021 - 4096 = -1075
  EXPECT_DOUBLE_EQ(s.Decode(data, 3), 0.5 * -1075 + 10);

  // 16 bits from bit 7: plain big-endian 0x1234.
  DbcSignal be;
  be.start_bit = 7;
  be.length = 16;
  be.little_endian = false;
  const uint8_t word[2] = {0x12, 0x34};
  EXPECT_DOUBLE_EQ(be.Decode(word, 2), 0x1234);

  // Start bit 12 (byte 1, bit 4), 10 bits: byte 1 bits 4..0 = 10101, byte 2
  // bits 7..3 = 10101 -> 1010110101b = 693.
  DbcSignal odd;
  odd.start_bit = 12;
  odd.length = 10;
  odd.little_endian = false;
  const uint8_t bytes[3] = {0x00, 0x15, 0xA8};
  EXPECT_DOUBLE_EQ(odd.Decode(bytes, 3), 693);

  // The DBC's Status.Mode: bits 7..4 of byte 0.
  auto dbc = ParseDbc(kDbc);
  ASSERT_TRUE(dbc.ok());
  const DbcMessage* status = dbc->Message("Status");
  ASSERT_NE(status, nullptr);
  EXPECT_DOUBLE_EQ(status->Signal("Mode")->Decode(data, 3), 0xA);
  EXPECT_DOUBLE_EQ(status->Signal("Temp")->Decode(data, 3), 0.5 * -1075 + 10);
  EXPECT_DOUBLE_EQ(status->Signal("Raw")->Decode(data, 3), 0.25 * -806 - 1);
}

TEST(DbcSignalDecode, FitsIn) {
  DbcSignal intel;
  intel.start_bit = 32;
  intel.length = 32;
  EXPECT_TRUE(intel.FitsIn(8));
  EXPECT_FALSE(intel.FitsIn(7));
  DbcSignal motorola;
  motorola.little_endian = false;
  motorola.start_bit = 7;
  motorola.length = 64;
  EXPECT_TRUE(motorola.FitsIn(8));
  EXPECT_FALSE(motorola.FitsIn(7));
  motorola.start_bit = 0;  // byte 0 bit 0, then continues in byte 1
  motorola.length = 2;
  EXPECT_TRUE(motorola.FitsIn(2));
  EXPECT_FALSE(motorola.FitsIn(1));
}

// A hand-built signal outside what the parser accepts (start bit near
// INT_MAX) neither fits nor decodes to anything but the offset; before the
// layout check `start_bit + i` overflowed (signed overflow, UBSan). Huge
// lengths and negative start bits are refused the same way.
TEST(DbcSignalDecode, ImplausibleLayoutNeitherFitsNorDecodes) {
  const uint8_t data[64] = {0xFF, 0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF};
  for (bool little_endian : {true, false}) {
    DbcSignal s;
    s.little_endian = little_endian;
    s.length = 64;
    s.offset = -7;
    for (int start_bit : {512, 1 << 20, INT_MAX, -1, INT_MIN}) {
      s.start_bit = start_bit;
      EXPECT_FALSE(s.FitsIn(64)) << start_bit;
      EXPECT_EQ(s.Decode(data, 64), -7.0) << start_bit;
    }
    s.start_bit = 0;
    s.length = INT_MAX;
    EXPECT_FALSE(s.FitsIn(64));
    EXPECT_EQ(s.Decode(data, 64), -7.0);
    s.length = 8;  // and a plausible one still decodes: Intel byte 0; Motorola bit 0, then byte 1 bits 7..1
    EXPECT_EQ(s.Decode(data, 64), little_endian ? 255.0 - 7.0 : 128.0 - 7.0);
  }
}

// ---------------------------------------------------------------------------
// Position decoding

TEST(CanPositionDecoder, DefaultLayoutIncludingNegativePositions) {
  PositionDecoder decoder;
  EXPECT_EQ(decoder.id(), 0x310u);
  EXPECT_FALSE(decoder.extended());

  auto p = decoder.Decode(Parse("(1.0) can0 310#E8030000D0070000"));
  ASSERT_TRUE(p);
  EXPECT_DOUBLE_EQ((*p)[0], 1.0);
  EXPECT_DOUBLE_EQ((*p)[1], 2.0);

  // -1500 um = 0xFFFFFA24, INT32_MIN um = 0x80000000.
  p = decoder.Decode(Parse("(1.0) can0 310#24FAFFFF00000080"));
  ASSERT_TRUE(p);
  EXPECT_DOUBLE_EQ((*p)[0], -1.5);
  EXPECT_DOUBLE_EQ((*p)[1], -2147483.648);

  EXPECT_FALSE(decoder.Decode(Parse("(1.0) can0 311#E8030000D0070000")));       // other id
  EXPECT_FALSE(decoder.Decode(Parse("(1.0) can0 00000310#E8030000D0070000")));  // extended 0x310
  EXPECT_FALSE(decoder.Decode(Parse("(1.0) can0 310#E8030000D00700")));         // 7 bytes
  EXPECT_FALSE(decoder.Decode(Parse("(1.0) can0 310#R8")));                     // remote frame
  CanFrame err = Parse("(1.0) can0 310#E8030000D0070000");
  err.error = true;
  EXPECT_FALSE(decoder.Decode(err));
}

TEST(CanPositionDecoder, FromDbcMotorolaWithFactorAndOffset) {
  const char* text =
      "BO_ 1552 GantryPosition: 6 Gantry\n"
      " SG_ X : 7|24@0- (0.01,-100) [0|0] \"mm\" Vector__XXX\n"
      " SG_ Y : 31|16@0+ (0.1,0) [0|0] \"mm\" Vector__XXX\n";
  auto dbc = ParseDbc(text);
  ASSERT_TRUE(dbc.ok()) << dbc.error().message;
  auto decoder = PositionDecoder::FromDbc(*dbc);
  ASSERT_TRUE(decoder.ok()) << decoder.error().message;
  EXPECT_EQ(decoder->id(), 0x610u);

  // X = 0xFFFF9C = -100 -> 0.01 * -100 - 100 = -101; Y = 0x012C = 300 -> 30.
  auto p = decoder->Decode(Parse("(1.0) can0 610#FFFF9C012C00"));
  ASSERT_TRUE(p);
  EXPECT_DOUBLE_EQ((*p)[0], -101.0);
  EXPECT_DOUBLE_EQ((*p)[1], 30.0);
  EXPECT_FALSE(decoder->Decode(Parse("(1.0) can0 610#FFFF9C01")));  // Y needs byte 4
  EXPECT_FALSE(decoder->Decode(Parse("(1.0) can0 310#E8030000D0070000")));
}

TEST(CanPositionDecoder, FromDbcNeedsGantryPositionWithXAndY) {
  auto no_message = ParseDbc("BO_ 784 Other: 8 N\n SG_ X : 0|8@1+ (1,0) [0|0] \"\" N\n");
  ASSERT_TRUE(no_message.ok());
  EXPECT_FALSE(PositionDecoder::FromDbc(*no_message).ok());
  auto no_y = ParseDbc("BO_ 784 GantryPosition: 8 N\n SG_ X : 0|8@1+ (1,0) [0|0] \"\" N\n");
  ASSERT_TRUE(no_y.ok());
  auto r = PositionDecoder::FromDbc(*no_y);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("Y"), std::string::npos);
}

}  // namespace
}  // namespace combwatch

namespace combwatch {
namespace {

TEST(CanShift, MovesTheTimestampAndKeepsTheRest) {
  EXPECT_EQ(ShiftCandumpTimestamp("(1723716000.123456) can0 310#E8030000D0070000", 30'000'000'000),
            "(1723716030.123456) can0 310#E8030000D0070000");
  EXPECT_EQ(ShiftCandumpTimestamp("(1723716000.123456) vcan1 20000040#0000000000000000 R", -123'457'000),
            "(1723715999.999999) vcan1 20000040#0000000000000000 R");
  EXPECT_EQ(ShiftCandumpTimestamp("(0000000001.5) can0 310#00", 0), "(0000000001.500000) can0 310#00");
  EXPECT_EQ(ShiftCandumpTimestamp("\n (1.100000) can0 310#00", 1000), "\n (0000000001.100001) can0 310#00");
  EXPECT_FALSE(ShiftCandumpTimestamp("can0 310#00", 1));
  EXPECT_FALSE(ShiftCandumpTimestamp("(12x.5) can0 310#00", 1));
  EXPECT_FALSE(ShiftCandumpTimestamp("(1.000000) can0 310#00", -2'000'000'000));
  // The shifted line still parses, to the shifted time (microsecond lines).
  auto f = ParseCandumpLine(*ShiftCandumpTimestamp("(1723716000.123456) can0 310#E803", -7'000'000'000));
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(f->timestamp_ns, 1723715993123456000LL);
}

TEST(CanErrorClassNames, RoundTrip) {
  for (const char* name : {"tx_timeout", "lost_arbitration", "controller", "protocol", "transceiver", "ack", "bus_off",
                           "bus_error", "restarted", "counter"}) {
    auto bit = CanErrorClassBit(name);
    ASSERT_TRUE(bit) << name;
    EXPECT_EQ(CanErrorClasses(*bit), std::vector<std::string>{name});
  }
  EXPECT_FALSE(CanErrorClassBit("unspecified"));
  EXPECT_FALSE(CanErrorClassBit("bus-off"));
}

}  // namespace
}  // namespace combwatch
