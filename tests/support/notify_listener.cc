#include "tests/support/notify_listener.h"

#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <random>
#include <sstream>

namespace combwatch::testing {

bool NotifyMessage::Has(const std::string& key, const std::string& value) const {
  auto it = fields.find(key);
  return it != fields.end() && it->second == value;
}

namespace {

Error Errno(const std::string& what) { return Error{"notify listener: " + what + ": " + std::strerror(errno)}; }

}  // namespace

Result<std::unique_ptr<NotifyListener>> NotifyListener::Create(Address address) {
  std::unique_ptr<NotifyListener> l(new NotifyListener());
  l->fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (l->fd_ < 0) return Errno("socket(AF_UNIX, SOCK_DGRAM)");

  sockaddr_un sa{};
  sa.sun_family = AF_UNIX;
  socklen_t len = 0;
  std::random_device rd;
  const std::string tag = std::to_string(::getpid()) + "-" + std::to_string(rd());
  if (address == Address::kAbstract) {
    const std::string name = "combwatch-notify-" + tag;
    sa.sun_path[0] = '\0';  // abstract: no file, gone with the socket
    std::memcpy(sa.sun_path + 1, name.data(), name.size());
    len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + 1 + name.size());
    l->socket_name_ = "@" + name;
  } else {
    const char* tmp = std::getenv("TMPDIR");
    std::string pattern = std::string(tmp && *tmp ? tmp : "/tmp") + "/combwatch-notify-XXXXXX";
    std::vector<char> buf(pattern.begin(), pattern.end());
    buf.push_back('\0');
    if (::mkdtemp(buf.data()) == nullptr) return Errno("mkdtemp " + pattern);
    l->temp_dir_ = buf.data();
    const std::string path = l->temp_dir_ + "/notify";
    if (path.size() >= sizeof(sa.sun_path)) return Error{"notify listener: socket path too long: " + path};
    std::memcpy(sa.sun_path, path.c_str(), path.size() + 1);
    len = static_cast<socklen_t>(sizeof(sa));
    l->socket_name_ = path;
  }
  if (::bind(l->fd_, reinterpret_cast<sockaddr*>(&sa), len) != 0) return Errno("bind " + l->socket_name_);
  const int on = 1;
  if (::setsockopt(l->fd_, SOL_SOCKET, SO_PASSCRED, &on, sizeof on) != 0) return Errno("SO_PASSCRED");
  if (::setsockopt(l->fd_, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on) != 0) return Errno("SO_TIMESTAMPNS");
  return l;
}

NotifyListener::~NotifyListener() {
  if (fd_ >= 0) ::close(fd_);
  if (!temp_dir_.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(temp_dir_, ec);
  }
}

bool NotifyListener::ReceiveOne(std::chrono::milliseconds timeout) {
  pollfd p{fd_, POLLIN, 0};
  const int ready = ::poll(&p, 1, static_cast<int>(timeout.count()));
  if (ready <= 0) return false;

  char data[4096];  // sd_notify states are short; systemd itself reads at most PIPE_BUF
  iovec iov{data, sizeof data};
  alignas(cmsghdr) char control[CMSG_SPACE(sizeof(ucred)) + CMSG_SPACE(sizeof(timespec))];
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control;
  msg.msg_controllen = sizeof control;
  const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT | MSG_CMSG_CLOEXEC);
  if (n < 0) return false;

  NotifyMessage m;
  m.text.assign(data, static_cast<size_t>(n));
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level != SOL_SOCKET) continue;
    if (c->cmsg_type == SCM_CREDENTIALS) {
      ucred cred{};
      std::memcpy(&cred, CMSG_DATA(c), sizeof cred);
      m.sender_pid = cred.pid;
    } else if (c->cmsg_type == SCM_TIMESTAMPNS) {
      timespec ts{};
      std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
      m.received_ns = int64_t(ts.tv_sec) * 1000000000 + ts.tv_nsec;
    }
  }
  std::istringstream lines(m.text);
  std::string line;
  while (std::getline(lines, line)) {
    const size_t eq = line.find('=');
    if (eq == std::string::npos || eq == 0) continue;
    m.fields[line.substr(0, eq)] = line.substr(eq + 1);
  }
  messages_.push_back(std::move(m));
  return true;
}

std::optional<NotifyMessage> NotifyListener::Next(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (next_ >= messages_.size()) {
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) return std::nullopt;
    ReceiveOne(std::chrono::ceil<std::chrono::milliseconds>(deadline - now));
  }
  return messages_[next_++];
}

std::optional<NotifyMessage> NotifyListener::WaitFor(const std::string& key, const std::string& value,
                                                     std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    while (wait_cursor_ < messages_.size()) {
      const NotifyMessage& m = messages_[wait_cursor_++];
      if (m.Has(key, value)) return m;
    }
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) return std::nullopt;
    ReceiveOne(std::chrono::ceil<std::chrono::milliseconds>(deadline - now));
  }
}

const std::vector<NotifyMessage>& NotifyListener::Drain() {
  while (ReceiveOne(std::chrono::milliseconds(0))) {
  }
  return messages_;
}

}  // namespace combwatch::testing
