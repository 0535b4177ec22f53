#include "eto/testing/scratch.h"

#include <unistd.h>

#include <opencv2/core/persistence.hpp>

#include <cstdlib>
#include <filesystem>

#include "eto/io/image_io.h"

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

std::optional<KnownPair> OpenCvGrafPair() {
  const std::string dir = ETO_OPENCV_DATA;
  if (!std::filesystem::exists(dir + "/graf1.png")) return std::nullopt;
  cv::FileStorage fs(dir + "/H1to3p.xml", cv::FileStorage::READ);
  cv::Mat H;
  fs["H13"] >> H;
  if (H.size() != cv::Size(3, 3)) return std::nullopt;
  return KnownPair{LoadImage(dir + "/graf1.png"), LoadImage(dir + "/graf3.png"), cv::Matx33d(H)};
}

}  // namespace eto::testing
