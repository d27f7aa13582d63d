#include "core/scan/scan_internal.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace combwatch::scan_detail {

std::string Printable(std::string_view text, size_t max_chars) {
  std::string out = "\"";
  for (size_t i = 0; i < text.size() && i < max_chars; ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    out += (c >= 0x20 && c < 0x7F) ? static_cast<char>(c) : '?';
  }
  if (text.size() > max_chars) out += "...";
  out += "\"";
  return out;
}

Result<OpenedFile> OpenRegularFile(const std::filesystem::path& path, uint64_t max_bytes) {
  // O_NONBLOCK so that a FIFO planted in a scan cannot hang the reader; it
  // has no effect on regular files.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) return Error{std::string("cannot open: ") + std::strerror(errno)};
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    ::close(fd);
    return Error{std::string("cannot stat: ") + std::strerror(e)};
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return Error{"not a regular file"};
  }
  const uint64_t size = static_cast<uint64_t>(st.st_size);
  if (size > max_bytes) {
    ::close(fd);
    return Error{"file is " + std::to_string(size) + " bytes, above the limit of " + std::to_string(max_bytes)};
  }
  std::FILE* f = ::fdopen(fd, "rb");
  if (!f) {
    const int e = errno;
    ::close(fd);
    return Error{std::string("cannot open: ") + std::strerror(e)};
  }
  OpenedFile out;
  out.file.reset(f);
  out.size_bytes = size;
  return out;
}

}  // namespace combwatch::scan_detail
