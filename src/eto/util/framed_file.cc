#include "eto/util/framed_file.h"

#include <cstring>

#include "eto/util/check.h"

namespace eto {

namespace {
constexpr size_t kPrefix = 20;  // magic + version + header length
}

std::string FrameFile(const char (&magic)[8], uint32_t version, const std::string& header,
                      const std::string& data) {
  std::string file(magic, 8);
  const uint64_t length = header.size();
  file.append(reinterpret_cast<const char*>(&version), 4);
  file.append(reinterpret_cast<const char*>(&length), 8);
  file.reserve(file.size() + header.size() + data.size());
  file += header;
  file += data;
  return file;
}

Frame ParseFrame(const std::string& bytes, const char (&magic)[8], uint32_t version,
                 const std::string& what, const std::string& path) {
  const auto bad = [&](const std::string& why) {
    return InvalidInput(fmt::format("{} '{}' is not usable: {}", what, path, why));
  };
  if (bytes.size() < kPrefix || std::memcmp(bytes.data(), magic, 8) != 0)
    throw bad(fmt::format("it does not start with the signature {} (is it a {}?)",
                          std::string(magic, strnlen(magic, 8)), what));
  Frame f;
  uint64_t length = 0;
  std::memcpy(&f.version, bytes.data() + 8, 4);
  std::memcpy(&length, bytes.data() + 12, 8);
  if (f.version != version)
    throw bad(fmt::format("format version {} (this eto reads version {})", f.version, version));
  if (length > bytes.size() - kPrefix) throw bad("the header is truncated");
  f.header = bytes.substr(kPrefix, length);
  f.data_start = kPrefix + length;
  return f;
}

}  // namespace eto
