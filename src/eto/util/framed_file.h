// The container of eto's binary files (weights .etow, photo packs .etop): an 8-byte magic,
// a uint32 format version, a uint64 header length L, L bytes of header (JSON text), then the
// data. Integers little-endian.
#pragma once

#include <cstdint>
#include <string>

namespace eto {

// The whole file for `header` and `data`.
std::string FrameFile(const char (&magic)[8], uint32_t version, const std::string& header,
                      const std::string& data);

struct Frame {
  uint32_t version = 0;
  std::string header;     // the header text
  size_t data_start = 0;  // offset of the data in the file's bytes
};

// Splits a file's bytes; throws InvalidInput "<what> '<path>' is not usable: ..." when the
// magic is wrong, the version is not `version` or the header is truncated.
Frame ParseFrame(const std::string& bytes, const char (&magic)[8], uint32_t version,
                 const std::string& what, const std::string& path);

}  // namespace eto
