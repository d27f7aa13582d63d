#include "core/scan/image_header.h"

#include "core/scan/scan_internal.h"

#include <array>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <optional>
#include <vector>

namespace combwatch::scan_detail {
namespace {

constexpr std::array<uint8_t, 8> kPngSignature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
constexpr int kPngHeaderBytes = 8 + 8 + 13;  // signature, chunk length and type, IHDR data

// The first IFD may not hold more entries than this; real writers use ~20.
constexpr uint32_t kMaxTiffIfdEntries = 4096;

uint32_t BigEndian32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) << 24 | static_cast<uint32_t>(p[1]) << 16 | static_cast<uint32_t>(p[2]) << 8 |
         static_cast<uint32_t>(p[3]);
}

// Reads exactly n bytes at offset; false when the file is shorter.
bool ReadAt(std::FILE* f, uint64_t offset, void* out, size_t n) {
  if (offset > static_cast<uint64_t>(INT64_MAX)) return false;
  if (fseeko(f, static_cast<off_t>(offset), SEEK_SET) != 0) return false;
  return std::fread(out, 1, n, f) == n;
}

Result<ImageHeader> ProbePng(const uint8_t* h, size_t n, const std::string& name) {
  if (n < kPngHeaderBytes) return Error::At(name, 0, "truncated PNG header");
  if (BigEndian32(h + 8) != 13 || std::memcmp(h + 12, "IHDR", 4) != 0)
    return Error::At(name, 0, "PNG does not start with an IHDR chunk");
  ImageHeader out;
  out.format = ImageHeader::Format::kPng;
  out.width = BigEndian32(h + 16);
  out.height = BigEndian32(h + 20);
  out.bits_per_sample = h[24];
  out.png_colour_type = h[25];
  switch (out.png_colour_type) {
    case 0: out.samples_per_pixel = 1; break;  // grayscale
    case 2: out.samples_per_pixel = 3; break;  // RGB
    case 3: out.samples_per_pixel = 1; break;  // palette (decodes to colour)
    case 4: out.samples_per_pixel = 2; break;  // grayscale + alpha
    case 6: out.samples_per_pixel = 4; break;  // RGBA
    default: return Error::At(name, 0, "PNG IHDR has invalid colour type " + std::to_string(out.png_colour_type));
  }
  // PNG limits both dimensions to 2^31 - 1 and forbids 0.
  if (out.width == 0 || out.height == 0 || out.width > INT32_MAX || out.height > INT32_MAX)
    return Error::At(name, 0, "PNG IHDR has invalid size " + std::to_string(out.width) + "x" +
                                  std::to_string(out.height));
  return out;
}

class TiffReader {
 public:
  TiffReader(std::FILE* f, uint64_t file_size, bool little_endian)
      : f_(f), file_size_(file_size), little_(little_endian) {}

  uint32_t U16(const uint8_t* p) const {
    return little_ ? (p[0] | p[1] << 8) : (p[0] << 8 | p[1]);
  }
  uint32_t U32(const uint8_t* p) const {
    return little_ ? (static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 |
                      static_cast<uint32_t>(p[2]) << 16 | static_cast<uint32_t>(p[3]) << 24)
                   : BigEndian32(p);
  }

  // First value of an IFD entry of type BYTE, SHORT or LONG.
  std::optional<uint32_t> FirstValue(const uint8_t* entry) const {
    const uint32_t type = U16(entry + 2);
    const uint32_t count = U32(entry + 4);
    const uint8_t* field = entry + 8;
    uint32_t size = 0;
    if (type == 1) size = 1;
    else if (type == 3) size = 2;
    else if (type == 4) size = 4;
    else return std::nullopt;
    if (count == 0) return std::nullopt;
    uint8_t buf[4];
    const uint8_t* p = field;
    if (static_cast<uint64_t>(size) * count > 4) {  // values stored elsewhere
      const uint32_t offset = U32(field);
      if (offset + uint64_t{size} > file_size_ || !ReadAt(f_, offset, buf, size)) return std::nullopt;
      p = buf;
    }
    if (size == 1) return p[0];
    if (size == 2) return U16(p);
    return U32(p);
  }

 private:
  std::FILE* f_;
  uint64_t file_size_;
  bool little_;
};

Result<ImageHeader> ProbeTiff(std::FILE* f, uint64_t file_size, const uint8_t* h, const std::string& name) {
  const bool little = h[0] == 'I';
  TiffReader tiff(f, file_size, little);
  const uint32_t magic = tiff.U16(h + 2);
  if (magic == 43) return Error::At(name, 0, "BigTIFF is not supported");
  if (magic != 42) return Error::At(name, 0, "not a TIFF file (bad magic number)");
  const uint32_t ifd = tiff.U32(h + 4);
  if (ifd < 8 || uint64_t{ifd} + 2 > file_size) return Error::At(name, 0, "TIFF first IFD offset outside the file");
  uint8_t count_bytes[2];
  if (!ReadAt(f, ifd, count_bytes, 2)) return Error::At(name, 0, "truncated TIFF header");
  const uint32_t count = tiff.U16(count_bytes);
  if (count == 0 || count > kMaxTiffIfdEntries) return Error::At(name, 0, "TIFF IFD has an implausible entry count");
  if (uint64_t{ifd} + 2 + uint64_t{count} * 12 > file_size) return Error::At(name, 0, "truncated TIFF IFD");
  std::vector<uint8_t> entries(static_cast<size_t>(count) * 12);
  if (!ReadAt(f, uint64_t{ifd} + 2, entries.data(), entries.size())) return Error::At(name, 0, "truncated TIFF IFD");

  ImageHeader out;
  out.format = ImageHeader::Format::kTiff;
  out.bits_per_sample = 1;    // TIFF defaults
  out.samples_per_pixel = 1;
  bool have_width = false, have_height = false;
  for (uint32_t i = 0; i < count; ++i) {
    const uint8_t* e = entries.data() + 12 * i;
    const uint32_t tag = tiff.U16(e);
    if (tag != 256 && tag != 257 && tag != 258 && tag != 277) continue;
    const auto v = tiff.FirstValue(e);
    if (!v) return Error::At(name, 0, "TIFF tag " + std::to_string(tag) + " has an unreadable value");
    switch (tag) {
      case 256: out.width = *v; have_width = true; break;            // ImageWidth
      case 257: out.height = *v; have_height = true; break;          // ImageLength
      case 258: out.bits_per_sample = static_cast<int>(*v); break;   // BitsPerSample
      case 277: out.samples_per_pixel = static_cast<int>(*v); break;  // SamplesPerPixel
    }
  }
  if (!have_width || !have_height) return Error::At(name, 0, "TIFF has no ImageWidth/ImageLength");
  if (out.width == 0 || out.height == 0) return Error::At(name, 0, "TIFF has an empty image");
  return out;
}

}  // namespace

Result<ImageHeader> ProbeImageHeader(const std::filesystem::path& path, const std::string& name,
                                     uint64_t max_file_bytes) {
  auto opened = OpenRegularFile(path, max_file_bytes);
  if (!opened) return Error::At(name, 0, opened.error().message);
  std::FILE* f = opened->file.get();
  const uint64_t file_size = opened->size_bytes;

  uint8_t h[kPngHeaderBytes] = {};
  const size_t n = file_size < sizeof h ? static_cast<size_t>(file_size) : sizeof h;
  if (!ReadAt(f, 0, h, n)) return Error::At(name, 0, "cannot read the header");
  if (n >= kPngSignature.size() && std::memcmp(h, kPngSignature.data(), kPngSignature.size()) == 0)
    return ProbePng(h, n, name);
  if (n >= 8 && ((h[0] == 'I' && h[1] == 'I') || (h[0] == 'M' && h[1] == 'M'))) return ProbeTiff(f, file_size, h, name);
  if (n < 8) return Error::At(name, 0, "file too short to be an image");
  return Error::At(name, 0, "not a PNG or TIFF file");
}

}  // namespace combwatch::scan_detail
