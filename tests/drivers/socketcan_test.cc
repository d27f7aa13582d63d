#include <gtest/gtest.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <sys/socket.h>
#include <net/if.h>
#include <unistd.h>

#include <chrono>

#include <cerrno>
#include <cstring>
#include <fstream>

#include "drivers/socketcan/can_reader.h"
#include "drivers/socketcan/scan_control.h"
#include "drivers/socketcan/socketcan_positions.h"
#include "tests/tests_common.h"

namespace combwatch::drivers {
namespace {

// A SOCK_SEQPACKET socketpair: one record per send, as a CAN_RAW socket delivers.
class CanPair : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, fds_), 0) << std::strerror(errno);
  }
  void TearDown() override {
    for (int fd : fds_)
      if (fd >= 0) ::close(fd);
  }
  void Send(uint32_t can_id, std::vector<uint8_t> data) {
    can_frame f{};
    f.can_id = can_id;
    f.len = static_cast<uint8_t>(data.size());
    if (!data.empty()) std::memcpy(f.data, data.data(), data.size());  // data() may be null when empty
    ASSERT_EQ(::send(fds_[1], &f, sizeof f, 0), static_cast<ssize_t>(sizeof f));
  }
  static std::vector<uint8_t> Position(int32_t x_um, int32_t y_um) {
    std::vector<uint8_t> d(8);
    std::memcpy(d.data(), &x_um, 4);  // little-endian host
    std::memcpy(d.data() + 4, &y_um, 4);
    return d;
  }
  int fds_[2] = {-1, -1};
};

TEST_F(CanPair, DecodesPositionsControlAndErrorClasses) {
  CanReader reader(fds_[0], PositionDecoder(), ScanControlDecoder(), "can1");
  Send(0x311, {1, 0x2A, 0x01, 0, 0});        // start scan 298
  Send(0x310, Position(1500, -250));          // 1.5 mm, -0.25 mm
  Send(0x123, {1, 2, 3});                     // unrelated id: counted, logged, not decoded
  Send(CAN_ERR_FLAG | CAN_ERR_BUSOFF | CAN_ERR_CRTL, std::vector<uint8_t>(8, 0));
  Send(CAN_ERR_FLAG | CAN_ERR_ACK, std::vector<uint8_t>(8, 0));
  Send(0x310 | CAN_RTR_FLAG, {});             // a remote request is no position
  Send(0x311, {0, 0x2A, 0x01, 0, 0});        // stop scan 298
  Send(0x311, {7, 0, 0, 0, 0});               // unknown command: not a ScanControl
  PositionBatch batch;
  CanStats stats;
  const int64_t before = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::system_clock::now().time_since_epoch()).count();
  ASSERT_TRUE(reader.ReadAvailable(&batch, &stats).ok());
  EXPECT_EQ(stats.frames, 8);
  EXPECT_EQ(stats.position_reports, 1);
  EXPECT_EQ(stats.control_messages, 2);
  EXPECT_EQ(stats.errors_by_class["bus_off"], 1);
  EXPECT_EQ(stats.errors_by_class["controller"], 1);
  EXPECT_EQ(stats.errors_by_class["ack"], 1);
  EXPECT_EQ(stats.errors_by_class.size(), 3u);
  // The error frames come decoded as well, for health to act on.
  ASSERT_EQ(batch.can_errors.size(), 2u);
  EXPECT_EQ(batch.can_errors[0].classes, uint32_t(CAN_ERR_BUSOFF | CAN_ERR_CRTL));
  EXPECT_EQ(batch.can_errors[1].classes, uint32_t(CAN_ERR_ACK));
  EXPECT_GT(batch.can_errors[0].timestamp_ns, 0);
  ASSERT_EQ(batch.reports.size(), 1u);
  EXPECT_DOUBLE_EQ(batch.reports[0].x_mm, 1.5);
  EXPECT_DOUBLE_EQ(batch.reports[0].y_mm, -0.25);
  // No SO_TIMESTAMP on a socketpair: the receive time on the system clock.
  EXPECT_GE(batch.reports[0].timestamp_ns, before - 1000000000LL);
  ASSERT_EQ(batch.control.size(), 2u);
  EXPECT_EQ(batch.control[0].kind, ScanControlEvent::Kind::kStart);
  EXPECT_EQ(batch.control[0].scan_number, 298);
  EXPECT_EQ(batch.control[1].kind, ScanControlEvent::Kind::kStop);
  ASSERT_EQ(batch.candump_lines.size(), 8u);
  // The can.log lines parse back to the frames that were read.
  auto line = ParseCandumpLine(batch.candump_lines[1]);
  ASSERT_TRUE(line.ok()) << batch.candump_lines[1];
  EXPECT_EQ(line->id, 0x310u);
  EXPECT_NE(batch.candump_lines[1].find(" can1 "), std::string::npos);
  auto err = ParseCandumpLine(batch.candump_lines[3]);
  ASSERT_TRUE(err.ok()) << batch.candump_lines[3];
  EXPECT_TRUE(err->error);
  // Drained: a second read finds nothing and does not block.
  PositionBatch empty;
  ASSERT_TRUE(reader.ReadAvailable(&empty, &stats).ok());
  EXPECT_TRUE(empty.candump_lines.empty());
}

// positions.position_id / control_id: a gantry whose reports are not on
// 0x310 / 0x311 (here 0x123 / 0x124, and an extended id) keeps its positions.
TEST_F(CanPair, ConfiguredIdsAreTheOnesDecoded) {
  CanReader reader(fds_[0], PositionDecoder(0x123), ScanControlDecoder(0x124));
  Send(0x124, {1, 7, 0, 0, 0});       // start scan 7
  Send(0x310, Position(1000, 1000));  // the default id: not this gantry's report
  Send(0x123, Position(2500, -500));
  Send(0x311, {0, 7, 0, 0, 0});       // the default control id: ignored
  PositionBatch batch;
  CanStats stats;
  ASSERT_TRUE(reader.ReadAvailable(&batch, &stats).ok());
  EXPECT_EQ(stats.position_reports, 1);
  EXPECT_EQ(stats.control_messages, 1);
  ASSERT_EQ(batch.reports.size(), 1u);
  EXPECT_DOUBLE_EQ(batch.reports[0].x_mm, 2.5);
  EXPECT_DOUBLE_EQ(batch.reports[0].y_mm, -0.5);
  ASSERT_EQ(batch.control.size(), 1u);
  EXPECT_EQ(batch.control[0].scan_number, 7);

  // An id above 0x7FF is an extended one.
  CanReader extended(fds_[0], PositionDecoder(0x18FF0010), ScanControlDecoder());
  Send(0x18FF0010 | CAN_EFF_FLAG, Position(100, 200));
  Send(0x0010, Position(1, 1));  // a standard id with the same low bits: not it
  PositionBatch b2;
  ASSERT_TRUE(extended.ReadAvailable(&b2, &stats).ok());
  ASSERT_EQ(b2.reports.size(), 1u);
  EXPECT_DOUBLE_EQ(b2.reports[0].x_mm, 0.1);

  SocketCanOptions o;
  o.position_id = 0x20000000;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
}

TEST_F(CanPair, MalformedRecordsAreCountedAndSkipped) {
  CanReader reader(fds_[0], PositionDecoder(), ScanControlDecoder());
  const char junk[10] = {};
  ASSERT_EQ(::send(fds_[1], junk, sizeof junk, 0), 10);
  std::vector<uint8_t> big(200, 0);
  ASSERT_EQ(::send(fds_[1], big.data(), big.size(), 0), 200);
  Send(0x310, Position(1000, 2000));
  PositionBatch batch;
  CanStats stats;
  ASSERT_TRUE(reader.ReadAvailable(&batch, &stats).ok());
  EXPECT_EQ(stats.errors_by_class["malformed_record"], 2);
  EXPECT_EQ(stats.frames, 1);
  ASSERT_EQ(batch.reports.size(), 1u);
  EXPECT_DOUBLE_EQ(batch.reports[0].y_mm, 2.0);
}

TEST_F(CanPair, ReadsAtMostTheConfiguredRecordsPerCall) {
  CanReader reader(fds_[0], PositionDecoder(), ScanControlDecoder());
  reader.set_max_records_per_call(3);
  for (int i = 0; i < 5; ++i) Send(0x310, Position(i * 1000, 0));
  PositionBatch batch;
  CanStats stats;
  ASSERT_TRUE(reader.ReadAvailable(&batch, &stats).ok());
  EXPECT_EQ(batch.reports.size(), 3u);
  ASSERT_TRUE(reader.ReadAvailable(&batch, &stats).ok());
  ASSERT_EQ(batch.reports.size(), 5u);
  EXPECT_DOUBLE_EQ(batch.reports[4].x_mm, 4.0);
}

TEST_F(CanPair, ClosedFdIsAnError) {
  CanReader reader(fds_[0], PositionDecoder(), ScanControlDecoder(), "can0");
  ::close(fds_[0]);
  const int closed = fds_[0];
  fds_[0] = -1;
  PositionBatch batch;
  CanStats stats;
  Status s = reader.ReadAvailable(&batch, &stats);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("can0"), std::string::npos);
  (void)closed;
}

TEST(CanErrorClasses, NamesEveryBit) {
  EXPECT_EQ(CanErrorClasses(CAN_ERR_TX_TIMEOUT | CAN_ERR_LOSTARB | CAN_ERR_PROT | CAN_ERR_TRX | CAN_ERR_BUSERROR |
                            CAN_ERR_RESTARTED | 0x200)
                .size(),
            7u);
  EXPECT_EQ(CanErrorClasses(0), std::vector<std::string>{"unspecified"});
  EXPECT_EQ(CanErrorClasses(CAN_ERR_PROT), std::vector<std::string>{"protocol"});
}

TEST(ScanControl, DbcMessageAndDefaults) {
  const std::string dbc_text =
      "BO_ 784 GantryPosition: 8 Gantry\n"
      " SG_ X : 0|32@1- (0.001,0) [-1e6|1e6] \"mm\" Daemon\n"
      " SG_ Y : 32|32@1- (0.001,0) [-1e6|1e6] \"mm\" Daemon\n"
      "BO_ 2147484418 ScanControl: 8 Gantry\n"  // extended id 0x302 (bit 31 set)
      " SG_ Command : 0|8@1+ (1,0) [0|1] \"\" Daemon\n"
      " SG_ ScanNumber : 8|32@1+ (1,0) [0|4294967295] \"\" Daemon\n";
  auto dbc = ParseDbc(dbc_text);
  ASSERT_TRUE(dbc.ok()) << dbc.error().message;
  auto decoder = ScanControlDecoder::FromDbc(*dbc);
  ASSERT_TRUE(decoder.ok()) << decoder.error().message;
  EXPECT_EQ(decoder->id(), 0x302u);
  EXPECT_TRUE(decoder->extended());
  CanFrame f;
  f.id = 0x302;
  f.extended = true;
  f.len = 8;
  f.data[0] = 1;
  f.data[1] = 0xFF;
  f.data[2] = 0xFF;
  f.data[3] = 0xFF;
  f.data[4] = 0xFF;
  auto c = decoder->Decode(f);
  ASSERT_TRUE(c.has_value());
  EXPECT_TRUE(c->start);
  EXPECT_EQ(c->scan_number, 4294967295LL);
  f.extended = false;
  EXPECT_FALSE(decoder->Decode(f).has_value());
  // No ScanControl in the DBC: the default layout.
  auto only_position = ParseDbc(dbc_text.substr(0, dbc_text.find("BO_ 2147484418")));
  ASSERT_TRUE(only_position.ok());
  auto fallback = ScanControlDecoder::FromDbc(*only_position);
  ASSERT_TRUE(fallback.ok());
  EXPECT_EQ(fallback->id(), 0x311u);
  // ScanControl without ScanNumber is an error.
  auto broken = ParseDbc("BO_ 785 ScanControl: 8 Gantry\n SG_ Command : 0|8@1+ (1,0) [0|1] \"\" Daemon\n");
  ASSERT_TRUE(broken.ok());
  auto bad = ScanControlDecoder::FromDbc(*broken);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("ScanNumber"), std::string::npos);
  // Default layout: too short is not a ScanControl.
  CanFrame short_frame;
  short_frame.id = 0x311;
  short_frame.len = 4;
  EXPECT_FALSE(ScanControlDecoder().Decode(short_frame).has_value());
}

TEST(SocketCan, OptionsAndDbcErrorsNameTheirSource) {
  SocketCanOptions options;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error));
  options.interface = "";
  EXPECT_FALSE(options.IsValid(&error));
  options.interface = "a-very-long-interface-name";
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("IFNAMSIZ"), std::string::npos);

  const auto dir = testing::TempDir("socketcan-dbc");
  SocketCanOptions with_dbc;
  with_dbc.dbc_file = (dir / "missing.dbc").string();
  auto r = MakeSocketCanPositions(with_dbc);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("missing.dbc"), std::string::npos);
  std::ofstream(dir / "nopos.dbc") << "BO_ 785 Other: 8 Gantry\n";
  with_dbc.dbc_file = (dir / "nopos.dbc").string();
  r = MakeSocketCanPositions(with_dbc);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("GantryPosition"), std::string::npos);
  EXPECT_NE(r.error().message.find("nopos.dbc"), std::string::npos);
}

TEST(SocketCan, LiveSocketOnVcan) {
  const int probe = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (probe < 0) GTEST_SKIP() << "no AF_CAN in this kernel: " << std::strerror(errno);
  ::close(probe);
  SocketCanOptions options;
  options.interface = "vcan0";
  auto source = MakeSocketCanPositions(options);
  ASSERT_TRUE(source.ok());
  Status s = (*source)->Open();
  if (!s.ok()) GTEST_SKIP() << s.error().message << " (create vcan0 to run this test)";
  ASSERT_GE((*source)->Fd(), 0);
  // Send a position on a second socket bound to vcan0 and read it back with a kernel timestamp.
  const int tx = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  ASSERT_GE(tx, 0);
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(if_nametoindex("vcan0"));
  ASSERT_EQ(::bind(tx, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  can_frame f{};
  f.can_id = 0x310;
  f.len = 8;
  ASSERT_EQ(::write(tx, &f, sizeof f), static_cast<ssize_t>(sizeof f));
  f.can_id = 0x555;  // filtered out
  ASSERT_EQ(::write(tx, &f, sizeof f), static_cast<ssize_t>(sizeof f));
  ::usleep(50000);
  PositionBatch batch;
  ASSERT_TRUE((*source)->Read(&batch).ok());
  ::close(tx);
  EXPECT_EQ(batch.reports.size(), 1u);
  EXPECT_EQ((*source)->Stats().frames, 1);
}

}  // namespace
}  // namespace combwatch::drivers
