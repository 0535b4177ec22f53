#include "eto/util/fs.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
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

std::string ReadTextFile(const std::string& path, const std::string& what) {
  std::string text = ReadFile(path, what);
  if (text.compare(0, 3, "\xEF\xBB\xBF") == 0) text.erase(0, 3);
  return text;
}

namespace {

// Writes all of `contents` to `fd`; false (errno set) on failure.
bool WriteAll(int fd, const std::string& contents) {
  size_t done = 0;
  while (done < contents.size()) {
    const ssize_t n = ::write(fd, contents.data() + done, contents.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      if (n == 0) errno = EIO;
      return false;
    }
    done += static_cast<size_t>(n);
  }
  return true;
}

// The temporary files of this writer are `.NAME.tmp<PID>.XXXXXX` beside the target. Removes
// those of processes that no longer run (a killed write), owned by this user.
void RemoveStaleTemporaries(const fs::path& dir, const std::string& name) {
  const std::string prefix = "." + name + ".tmp";
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string file = it->path().filename().string();
    if (file.rfind(prefix, 0) != 0) continue;
    const size_t dot = file.find('.', prefix.size());
    if (dot == std::string::npos) continue;
    const std::string pid_text = file.substr(prefix.size(), dot - prefix.size());
    if (pid_text.empty() || pid_text.find_first_not_of("0123456789") != std::string::npos) continue;
    const long pid = std::strtol(pid_text.c_str(), nullptr, 10);
    struct stat st {};
    if (::lstat(it->path().c_str(), &st) != 0 || !S_ISREG(st.st_mode) || st.st_uid != ::geteuid())
      continue;
    if (pid > 0 && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH)
      ::unlink(it->path().c_str());
  }
}

// A target that exists and is not a regular file (a device, a FIFO, a socket) is written in
// place, never replaced: /dev/stdout stays a terminal, /dev/full reports that it is full, and a
// FIFO without a reader is refused instead of waited on.
void WriteInPlace(const std::string& path, const std::string& contents) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) {
    const std::string why =
        errno == ENXIO ? "it is a FIFO that no process reads" : std::strerror(errno);
    throw InvalidInput(fmt::format("cannot write '{}': {}", path, why));
  }
  const int flags = ::fcntl(fd, F_GETFL);
  if (flags >= 0) ::fcntl(fd, F_SETFL, flags & ~O_NONBLOCK);  // a reader is there: block as usual
  const bool ok = WriteAll(fd, contents);
  const std::string why = ok ? "" : std::strerror(errno);
  ::close(fd);
  ETO_REQUIRE(ok, "cannot write '{}': {}", path, why);
}

}  // namespace

void WriteFileAtomic(const std::string& path, const std::string& contents) {
  ETO_REQUIRE(!path.empty(), "no output path was given");
  // A symbolic link stays a link: its target is what gets replaced.
  fs::path target(path);
  std::error_code ec;
  if (fs::is_symlink(fs::symlink_status(target, ec))) {
    const fs::path resolved = fs::weakly_canonical(target, ec);
    ETO_REQUIRE(!ec, "cannot write '{}': its link cannot be resolved: {}", path, ec.message());
    target = resolved;
  }
  struct stat existing {};
  const bool exists = ::stat(target.c_str(), &existing) == 0;
  if (exists && !S_ISREG(existing.st_mode)) {
    ETO_REQUIRE(!S_ISDIR(existing.st_mode), "cannot write '{}': it is a directory", path);
    WriteInPlace(target.string(), contents);
    return;
  }
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  ETO_REQUIRE(fs::is_directory(dir, ec), "cannot write '{}': folder '{}' does not exist", path,
              dir.string());
  const std::string name = target.filename().string();
  RemoveStaleTemporaries(dir, name);
  // mkstemp: a new file of an unpredictable name, created exclusively (O_EXCL), so a link
  // planted in a shared folder cannot redirect the write.
  std::string tmp = (dir / ("." + name + ".tmp" + std::to_string(::getpid()) + ".XXXXXX")).string();
  const int fd = ::mkostemp(tmp.data(), O_CLOEXEC);
  ETO_REQUIRE(fd >= 0, "cannot write '{}': {}", path, std::strerror(errno));
  const auto fail = [&](const std::string& why) {
    ::close(fd);
    ::unlink(tmp.c_str());
    throw InvalidInput(fmt::format("cannot write '{}': {}", path, why));
  };
  // A replaced file keeps its permissions; a new one gets 0666 less the umask, as open() does.
  mode_t mode = existing.st_mode & 07777;
  if (!exists) {
    const mode_t mask = ::umask(0);
    ::umask(mask);
    mode = 0666 & ~mask;
  }
  if (::fchmod(fd, mode) != 0) fail(std::strerror(errno));
  if (!WriteAll(fd, contents)) fail(std::strerror(errno));
  if (::fsync(fd) != 0) fail(std::strerror(errno));
  if (::close(fd) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw InvalidInput(fmt::format("cannot write '{}': {}", path, why));
  }
  if (std::rename(tmp.c_str(), target.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw InvalidInput(fmt::format("cannot write '{}': {}", path, why));
  }
  // The rename itself survives a crash once the folder is synced.
  const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
}

}  // namespace eto
