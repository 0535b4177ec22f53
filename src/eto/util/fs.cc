#include "eto/util/fs.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "eto/util/check.h"

namespace eto {

namespace fs = std::filesystem;

std::string ReadFile(const std::string& path, const std::string& what) {
  std::error_code ec;
  ETO_REQUIRE(!path.empty(), "no {} path was given", what);
  ETO_REQUIRE(fs::exists(path, ec), "{} '{}' does not exist", what, path);
  ETO_REQUIRE(!fs::is_directory(path, ec), "{} '{}' is a directory, not a file", what, path);
  std::ifstream in(path, std::ios::binary);
  ETO_REQUIRE(in.good(), "{} '{}' cannot be opened: {}", what, path, std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  ETO_REQUIRE(!in.bad(), "{} '{}' could not be read: {}", what, path, std::strerror(errno));
  return ss.str();
}

void WriteFileAtomic(const std::string& path, const std::string& contents) {
  ETO_REQUIRE(!path.empty(), "no output path was given");
  const fs::path target(path);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::error_code ec;
  ETO_REQUIRE(fs::is_directory(dir, ec), "cannot write '{}': folder '{}' does not exist", path,
              dir.string());
  const std::string tmp =
      (dir / ("." + target.filename().string() + ".tmp" + std::to_string(::getpid()))).string();
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  ETO_REQUIRE(fd >= 0, "cannot write '{}': {}", path, std::strerror(errno));
  size_t done = 0;
  while (done < contents.size()) {
    const ssize_t n = ::write(fd, contents.data() + done, contents.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      throw InvalidInput(fmt::format("cannot write '{}': {}", path, why));
    }
    done += static_cast<size_t>(n);
  }
  const bool synced = ::fsync(fd) == 0;
  const bool closed = ::close(fd) == 0;
  if (!synced || !closed || std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw InvalidInput(fmt::format("cannot write '{}': {}", path, why));
  }
}

}  // namespace eto
