#include "core/io/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace combwatch {

namespace fs = std::filesystem;

Error WriteError(const fs::path& path, const std::string& what, int err) {
  std::string message = what + ": " + std::strerror(err);
  if (const char* name = ::strerrorname_np(err)) message += std::string(" (") + name + ")";
  return Error::At(path.string(), 0, message);
}

Status CopyFileAtomically(const fs::path& from, const fs::path& to, const AtomicWriteOptions& options) {
  std::ifstream in(from, std::ios::binary);
  if (!in) return Error{from.string() + ": cannot read"};
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (in.bad()) return Error{from.string() + ": read failed"};
  return WriteFileAtomically(to, bytes.str(), options);
}

Status SyncDirectory(const fs::path& dir) {
  const fs::path d = dir.empty() ? fs::path(".") : dir;
  const int fd = ::open(d.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return WriteError(d, "cannot open directory for fsync", errno);
  const int rc = ::fsync(fd);
  const int e = errno;
  ::close(fd);
  if (rc != 0) return WriteError(d, "fsync", e);
  return Status::Ok();
}

Status WriteFileAtomically(const fs::path& path, std::string_view bytes, const AtomicWriteOptions& options) {
  static std::atomic<uint64_t> counter{0};
  std::string name(".");
  name.append(path.filename().string()).append(".").append(std::to_string(::getpid()));
  name.append("-").append(std::to_string(counter++)).append(".tmp");
  const fs::path tmp = path.parent_path() / name;
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, options.mode);
  if (fd < 0) return WriteError(tmp, "cannot create", errno);
  auto fail = [&](const fs::path& where, const char* what, int e) {
    if (fd >= 0) ::close(fd);
    ::unlink(tmp.c_str());
    return WriteError(where, what, e);
  };
  const char* p = bytes.data();
  size_t left = bytes.size();
  while (left > 0) {
    const ssize_t w = ::write(fd, p, left);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return fail(tmp, "write", w < 0 ? errno : EIO);
    p += w;
    left -= size_t(w);
  }
  // open() narrows the mode by the umask (the unit's UMask= keeps data
  // private); a script must be executable whatever the umask.
  if ((options.mode & 0111) != 0 && ::fchmod(fd, options.mode) != 0) return fail(tmp, "chmod", errno);
  if (options.sync && ::fsync(fd) != 0) return fail(tmp, "fsync", errno);
  if (::close(fd) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    return WriteError(tmp, "close", e);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    return WriteError(path, "rename", e);
  }
  if (options.sync) return SyncDirectory(path.parent_path());
  return Status::Ok();
}

}  // namespace combwatch
