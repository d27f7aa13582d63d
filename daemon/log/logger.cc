#include "daemon/log/logger.h"

#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>

#define SD_JOURNAL_SUPPRESS_LOCATION  // we send CODE_FILE/LINE/FUNC ourselves
#include <systemd/sd-journal.h>

#include "core/clock.h"

namespace combwatch::daemon {

bool FdIsJournalStream(const char* journal_stream, int fd) {
  if (journal_stream == nullptr || *journal_stream == '\0') return false;
  unsigned long long dev = 0, ino = 0;
  char tail = 0;
  // "<dev>:<ino>", both decimal (systemd.exec(5), $JOURNAL_STREAM).
  if (std::sscanf(journal_stream, "%llu:%llu%c", &dev, &ino, &tail) != 2) return false;
  struct stat st {};
  if (fstat(fd, &st) != 0) return false;
  return static_cast<unsigned long long>(st.st_dev) == dev && static_cast<unsigned long long>(st.st_ino) == ino;
}

namespace {

// sd_journal_sendv returns success and drops the event when journald's
// socket does not exist (it "fails silently" on ENOENT), so the journal sink
// is only used where that socket is present.
constexpr const char* kJournalSocket = "/run/systemd/journal/socket";
bool JournalListening() { return ::access(kJournalSocket, W_OK) == 0; }

}  // namespace

LogSink ChooseLogSink(const char* journal_stream, int fd, bool journal_listening) {
  return journal_listening && FdIsJournalStream(journal_stream, fd) ? LogSink::kJournal : LogSink::kStderr;
}

LogSink DetectLogSink() { return ChooseLogSink(std::getenv("JOURNAL_STREAM"), STDERR_FILENO, JournalListening()); }

bool LoggerOptions::IsValid(std::string* error) const {
  if (stderr_fd < 0) { *error = "stderr_fd must be >= 0"; return false; }
  if (identifier.empty() || identifier.find('\n') != std::string::npos) {
    *error = "identifier must be one non-empty line";
    return false;
  }
  return true;
}

namespace {

// journald field names: [A-Z0-9_], not starting with '_' (those are trusted
// fields journald sets itself) nor a digit.
std::string JournalFieldName(std::string_view key) {
  std::string name;
  name.reserve(key.size());
  for (char c : key) {
    if (c >= 'a' && c <= 'z') name += char(c - 'a' + 'A');
    else if ((c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_') name += c;
    else name += '_';
  }
  while (!name.empty() && name[0] == '_') name.erase(0, 1);
  if (name.empty() || (name[0] >= '0' && name[0] <= '9')) name = "FIELD_" + name;
  return name;
}

// Values on the stderr line: bare when simple, quoted otherwise; never a raw newline.
std::string LineValue(std::string_view v) {
  bool plain = !v.empty();
  for (char c : v) {
    if (c == ' ' || c == '"' || c == '=' || c == '\n' || c == '\t' || c == '\\') { plain = false; break; }
  }
  if (plain) return std::string(v);
  std::string out = "\"";
  for (char c : v) {
    if (c == '"' || c == '\\') { out += '\\'; out += c; }
    else if (c == '\n') out += "\\n";
    else if (c == '\t') out += "\\t";
    else out += c;
  }
  return out + "\"";
}

std::string OneLine(std::string_view v) {
  std::string out(v);
  for (char& c : out) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return out;
}

}  // namespace

Logger::Logger(LoggerOptions options)
    : options_(std::move(options)),
      sink_(options_.detect_sink ? DetectLogSink() : options_.sink),
      level_(options_.level) {
  if (sink_ == LogSink::kJournal && !options_.journal_writer && !JournalListening()) sink_ = LogSink::kStderr;
}

std::vector<std::string> Logger::JournalFields(LogLevel level, std::string_view component, std::string_view message,
                                               std::string_view scan_id, const std::vector<LogField>& fields,
                                               const std::source_location& where) const {
  std::vector<std::string> out;
  out.reserve(8 + fields.size());
  out.push_back("MESSAGE=" + std::string(message));  // journald keeps newlines in MESSAGE
  out.push_back("PRIORITY=" + std::to_string(static_cast<int>(level)));
  out.push_back("SYSLOG_IDENTIFIER=" + options_.identifier);
  if (!component.empty()) out.push_back("COMPONENT=" + std::string(component));
  if (!scan_id.empty()) out.push_back("SCAN_ID=" + std::string(scan_id));
  out.push_back(std::string("CODE_FILE=") + where.file_name());
  out.push_back("CODE_LINE=" + std::to_string(where.line()));
  out.push_back(std::string("CODE_FUNC=") + where.function_name());
  for (const auto& [key, value] : fields) out.push_back(JournalFieldName(key) + "=" + value);
  return out;
}

std::string Logger::StderrLine(int64_t time_ns, LogLevel level, std::string_view component, std::string_view message,
                               std::string_view scan_id, const std::vector<LogField>& fields) {
  const int millis = static_cast<int>((time_ns % 1000000000) / 1000000);
  char ms[8];
  std::snprintf(ms, sizeof ms, ".%03dZ", millis);
  std::string line = FormatUtc(time_ns, "%Y-%m-%dT%H:%M:%S") + ms;
  line += ' ';
  line += LogLevelName(level);
  line += ' ';
  line += component.empty() ? std::string("-") : OneLine(component);
  line += ": ";
  line += OneLine(message);
  if (!scan_id.empty() || !fields.empty()) {
    line += " (";
    bool first = true;
    auto add = [&](std::string_view k, std::string_view v) {
      if (!first) line += ' ';
      first = false;
      line += OneLine(k);
      line += '=';
      line += LineValue(v);
    };
    if (!scan_id.empty()) add("scan_id", scan_id);
    for (const auto& [k, v] : fields) add(k, v);
    line += ')';
  }
  return line;
}

void Logger::WriteStderr(const std::string& line) {
  std::string out = line + "\n";
  std::lock_guard<std::mutex> lock(write_mutex_);
  const char* p = out.data();
  size_t left = out.size();
  while (left > 0) {
    const ssize_t n = ::write(options_.stderr_fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      return;  // nowhere left to report it
    }
    p += n;
    left -= static_cast<size_t>(n);
  }
}

void Logger::Log(LogLevel level, std::string_view component, std::string_view message, std::string_view scan_id,
                 const std::vector<LogField>& fields, const std::source_location& where) {
  if (!Enabled(level)) return;
  if (sink_ == LogSink::kJournal) {
    const std::vector<std::string> journal = JournalFields(level, component, message, scan_id, fields, where);
    int rc;
    if (options_.journal_writer) {
      std::lock_guard<std::mutex> lock(write_mutex_);
      rc = options_.journal_writer(journal);
    } else {
      std::vector<struct iovec> iov(journal.size());
      for (size_t i = 0; i < journal.size(); ++i) {
        iov[i].iov_base = const_cast<char*>(journal[i].data());
        iov[i].iov_len = journal[i].size();
      }
      rc = sd_journal_sendv(iov.data(), static_cast<int>(iov.size()));  // thread-safe in libsystemd
    }
    if (rc >= 0) return;
    // Fall through: the journal refused it, stderr still reaches someone.
  }
  const int64_t now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::system_clock::now().time_since_epoch())
                             .count();
  std::string line = StderrLine(now_ns, level, component, message, scan_id, fields);
  // On the journal's stream (a failed send), a "<priority>" prefix keeps the
  // level: journald parses it (SyslogLevelPrefix=yes, the default).
  if (sink_ == LogSink::kJournal) {
    std::string prefix(1, '<');
    prefix += std::to_string(static_cast<int>(level));
    prefix += '>';
    line.insert(0, prefix);
  }
  WriteStderr(line);
}

}  // namespace combwatch::daemon
