#include "eto/testing/scratch.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>

namespace eto::testing {

std::string ScratchDir() {
  static const std::filesystem::path root = [] {
    std::string tmpl = (std::filesystem::temp_directory_path() / "eto_test_XXXXXX").string();
    const char* made = ::mkdtemp(tmpl.data());
    std::filesystem::path p = made ? made : tmpl;
    static const std::string keep = p.string();
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(keep, ec);
    });
    return p;
  }();
  static int counter = 0;
  const auto dir = root / std::to_string(counter++);
  std::filesystem::create_directories(dir);
  return dir.string();
}

}  // namespace eto::testing
