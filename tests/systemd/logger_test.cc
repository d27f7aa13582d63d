#include "daemon/log/logger.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "tests/tests_common.h"

namespace combwatch::daemon {
namespace {

namespace fs = std::filesystem;

// A file the logger writes its stderr lines to, read back by the test.
class LogFile {
 public:
  explicit LogFile(const std::string& name) : path_(testing::TempDir(name) / "stderr.log") {
    fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0600);
  }
  ~LogFile() { ::close(fd_); }
  int fd() const { return fd_; }
  std::vector<std::string> Lines() const {
    std::ifstream in(path_);
    std::vector<std::string> out;
    for (std::string line; std::getline(in, line);) out.push_back(line);
    return out;
  }

 private:
  fs::path path_;
  int fd_ = -1;
};

LoggerOptions StderrTo(int fd, LogLevel level = LogLevel::kInfo) {
  LoggerOptions o;
  o.level = level;
  o.detect_sink = false;
  o.sink = LogSink::kStderr;
  o.stderr_fd = fd;
  return o;
}

// The line without its timestamp (the one part a test cannot fix).
std::string WithoutTime(const std::string& line) {
  const size_t space = line.find(' ');
  return space == std::string::npos ? line : line.substr(space + 1);
}

TEST(LogLevel, NamesRoundTrip) {
  for (LogLevel l : {LogLevel::kError, LogLevel::kWarn, LogLevel::kInfo, LogLevel::kDebug}) {
    LogLevel parsed = LogLevel::kError;
    ASSERT_TRUE(ParseLogLevel(LogLevelName(l), &parsed)) << LogLevelName(l);
    EXPECT_EQ(parsed, l);
  }
  LogLevel l = LogLevel::kInfo;
  EXPECT_TRUE(ParseLogLevel("warning", &l));
  EXPECT_EQ(l, LogLevel::kWarn);
  EXPECT_FALSE(ParseLogLevel("Info", &l));
  EXPECT_FALSE(ParseLogLevel("", &l));
  // journald's PRIORITY values
  EXPECT_EQ(static_cast<int>(LogLevel::kError), 3);
  EXPECT_EQ(static_cast<int>(LogLevel::kDebug), 7);
}

TEST(Logger, StderrLineFormat) {
  // 2026-12-13T19:40:00.123Z
  const int64_t t = 1797190800LL * 1000000000LL + 123456789LL;
  EXPECT_EQ(Logger::StderrLine(t, LogLevel::kWarn, "camera", "frame timeout", "s1", {{"device", "cam 0"}}),
            "2026-12-13T19:40:00.123Z warn camera: frame timeout (scan_id=s1 device=\"cam 0\")");
  EXPECT_EQ(Logger::StderrLine(t, LogLevel::kInfo, "", "two\nlines", "", {}),
            "2026-12-13T19:40:00.123Z info -: two lines");
  EXPECT_EQ(Logger::StderrLine(t, LogLevel::kDebug, "scan", "x", "", {{"why", "a\"b\nc"}}),
            "2026-12-13T19:40:00.123Z debug scan: x (why=\"a\\\"b\\nc\")");
}

TEST(Logger, LevelFiltersAndChangesAtRuntime) {
  LogFile file("logger_level");
  Logger log(StderrTo(file.fd(), LogLevel::kWarn));
  log.Info("scan", "hidden");
  log.Warn("scan", "shown", "s7");
  log.Error("can", "bus off");
  log.SetLevel(LogLevel::kDebug);
  EXPECT_EQ(log.level(), LogLevel::kDebug);
  log.Debug("klt", "now visible");
  log.SetLevel(LogLevel::kError);
  log.Warn("scan", "hidden again");
  const auto lines = file.Lines();
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(WithoutTime(lines[0]), "warn scan: shown (scan_id=s7)");
  EXPECT_EQ(WithoutTime(lines[1]), "error can: bus off");
  EXPECT_EQ(WithoutTime(lines[2]), "debug klt: now visible");
}

TEST(Logger, JournalFieldsCarryTheStructure) {
  std::vector<std::vector<std::string>> sent;
  LoggerOptions o;
  o.detect_sink = false;
  o.sink = LogSink::kJournal;
  o.identifier = "combwatchd";
  o.journal_writer = [&](const std::vector<std::string>& fields) {
    sent.push_back(fields);
    return 0;
  };
  Logger log(o);
  ASSERT_EQ(log.sink(), LogSink::kJournal);
  const int line = __LINE__ + 1;
  log.Warn("camera", "frame timeout", "hive0-A-1", {{"device", "cam0"}, {"frame-id", "12"}, {"_PID", "1"}});
  log.Debug("camera", "not sent at info");
  ASSERT_EQ(sent.size(), 1u);
  const std::vector<std::string>& f = sent[0];
  auto has = [&](const std::string& field) { return std::find(f.begin(), f.end(), field) != f.end(); };
  EXPECT_EQ(f[0], "MESSAGE=frame timeout");
  EXPECT_TRUE(has("PRIORITY=4"));
  EXPECT_TRUE(has("SYSLOG_IDENTIFIER=combwatchd"));
  EXPECT_TRUE(has("COMPONENT=camera"));
  EXPECT_TRUE(has("SCAN_ID=hive0-A-1"));
  EXPECT_TRUE(has("CODE_LINE=" + std::to_string(line)));
  EXPECT_TRUE(has(std::string("CODE_FILE=") + __FILE__));
  EXPECT_TRUE(has("DEVICE=cam0"));
  EXPECT_TRUE(has("FRAME_ID=12"));
  EXPECT_TRUE(has("PID=1")) << "a caller cannot forge journald's trusted _ fields";
  EXPECT_TRUE(std::any_of(f.begin(), f.end(), [](const std::string& s) { return s.rfind("CODE_FUNC=", 0) == 0; }));
}

TEST(Logger, AFailedJournalSendGoesToStderr) {
  LogFile file("logger_fallback");
  LoggerOptions o = StderrTo(file.fd());
  o.sink = LogSink::kJournal;
  o.journal_writer = [](const std::vector<std::string>&) { return -ECONNREFUSED; };
  Logger log(o);
  log.Error("metrics", "bind failed", "", {{"bind", "127.0.0.1:9464"}});
  const auto lines = file.Lines();
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0].substr(0, 3), "<3>");
  EXPECT_EQ(WithoutTime(lines[0]), "error metrics: bind failed (bind=127.0.0.1:9464)");
}

TEST(Logger, WithoutJournaldTheJournalSinkIsNotUsed) {
  // sd_journal_sendv reports success and drops the event when journald's
  // socket is missing (this sandbox, a container), so asking for the journal
  // there must give stderr lines instead.
  if (fs::exists("/run/systemd/journal/socket")) GTEST_SKIP() << "a journal is running here";
  LogFile file("logger_real_journal");
  LoggerOptions o = StderrTo(file.fd());
  o.sink = LogSink::kJournal;
  Logger log(o);
  EXPECT_EQ(log.sink(), LogSink::kStderr);
  log.Warn("can", "bus off", "s9");
  const auto lines = file.Lines();
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(WithoutTime(lines[0]), "warn can: bus off (scan_id=s9)");
}

TEST(Logger, JournalStreamMatchesOnlyTheSameDeviceAndInode) {
  LogFile file("logger_stream");
  struct stat st {};
  ASSERT_EQ(fstat(file.fd(), &st), 0);
  const std::string same = std::to_string(st.st_dev) + ":" + std::to_string(st.st_ino);
  const std::string other = std::to_string(st.st_dev) + ":" + std::to_string(st.st_ino + 1);
  EXPECT_TRUE(FdIsJournalStream(same.c_str(), file.fd()));
  EXPECT_FALSE(FdIsJournalStream(other.c_str(), file.fd()));
  EXPECT_FALSE(FdIsJournalStream(nullptr, file.fd()));
  EXPECT_FALSE(FdIsJournalStream("", file.fd()));
  EXPECT_FALSE(FdIsJournalStream((same + "x").c_str(), file.fd()));
  EXPECT_FALSE(FdIsJournalStream("garbage", file.fd()));
  EXPECT_FALSE(FdIsJournalStream(same.c_str(), 987));  // not open
  EXPECT_EQ(ChooseLogSink(same.c_str(), file.fd(), true), LogSink::kJournal);
  EXPECT_EQ(ChooseLogSink(same.c_str(), file.fd(), false), LogSink::kStderr);
  EXPECT_EQ(ChooseLogSink(other.c_str(), file.fd(), true), LogSink::kStderr);
  EXPECT_EQ(ChooseLogSink(nullptr, file.fd(), true), LogSink::kStderr);

  // DetectLogSink looks at fd 2 and $JOURNAL_STREAM (as systemd sets them).
  struct stat err {};
  ASSERT_EQ(fstat(STDERR_FILENO, &err), 0);
  const char* saved = std::getenv("JOURNAL_STREAM");
  const std::string saved_value = saved ? saved : "";
  setenv("JOURNAL_STREAM", (std::to_string(err.st_dev) + ":" + std::to_string(err.st_ino)).c_str(), 1);
  const bool journald = fs::exists("/run/systemd/journal/socket");
  EXPECT_EQ(DetectLogSink(), journald ? LogSink::kJournal : LogSink::kStderr);
  setenv("JOURNAL_STREAM", other.c_str(), 1);
  EXPECT_EQ(DetectLogSink(), LogSink::kStderr);
  unsetenv("JOURNAL_STREAM");
  EXPECT_EQ(DetectLogSink(), LogSink::kStderr);
  if (saved) setenv("JOURNAL_STREAM", saved_value.c_str(), 1);
}

TEST(Logger, LinesFromManyThreadsNeverInterleave) {
  LogFile file("logger_threads");
  Logger log(StderrTo(file.fd()));
  constexpr int kThreads = 4, kLines = 250;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&log, t] {
      const std::string payload(200, char('a' + t));  // long lines make a torn write visible
      for (int i = 0; i < kLines; ++i) {
        if (i == kLines / 2) log.SetLevel(LogLevel::kInfo);  // racing level changes are fine
        log.Info("worker" + std::to_string(t), payload, "", {{"i", std::to_string(i)}});
      }
    });
  }
  for (auto& th : threads) th.join();
  const auto lines = file.Lines();
  ASSERT_EQ(lines.size(), size_t(kThreads * kLines));
  for (const std::string& line : lines) {
    const std::string rest = WithoutTime(line);
    ASSERT_EQ(rest.rfind("info worker", 0), 0u) << line;
    const char t = rest[11];
    const std::string expected_payload(200, char('a' + (t - '0')));
    EXPECT_NE(rest.find(": " + expected_payload + " (i="), std::string::npos) << line;
  }
}

TEST(LoggerOptions, Validation) {
  LoggerOptions o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why));
  o.identifier = "";
  EXPECT_FALSE(o.IsValid(&why));
  o.identifier = "x";
  o.stderr_fd = -1;
  EXPECT_FALSE(o.IsValid(&why));
}

}  // namespace
}  // namespace combwatch::daemon
