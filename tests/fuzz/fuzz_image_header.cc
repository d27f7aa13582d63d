// Fuzzes the image header check (core/scan/image_header.h) on a file holding
// the input: PNG IHDR and TIFF IFD parsing with offsets from the input. A
// header it accepts has positive dimensions within 32 bits.
#include <cstdlib>
#include <string_view>

#include "core/scan/image_header.h"
#include "tests/fuzz/harness.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = combwatch::fuzz::ScratchDir() / "image";
  combwatch::fuzz::WriteFile(path, std::string_view(reinterpret_cast<const char*>(data), size));
  const auto header = combwatch::scan_detail::ProbeImageHeader(path, "image", 1 << 20);
  if (header && (header->width <= 0 || header->height <= 0 || header->width > 0xFFFFFFFFLL ||
                 header->height > 0xFFFFFFFFLL))
    std::abort();
  return 0;
}
