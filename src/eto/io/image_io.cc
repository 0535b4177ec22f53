#include "eto/io/image_io.h"

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <set>

#include "eto/image/image.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto {

namespace {

// True when the encoded bytes may carry an alpha channel that a colour decode would drop.
bool MayHaveAlpha(const std::string& bytes) {
  static const char kPng[] = "\x89PNG\r\n\x1a\n";
  if (bytes.size() >= 26 && std::memcmp(bytes.data(), kPng, 8) == 0) {
    const unsigned char colour_type = static_cast<unsigned char>(bytes[25]);
    return colour_type == 4 || colour_type == 6;  // grey+alpha, RGBA
  }
  const bool tiff = bytes.size() >= 4 &&
                    (bytes.compare(0, 4, "II*\0", 4) == 0 || bytes.compare(0, 4, "MM\0*", 4) == 0);
  const bool webp = bytes.size() >= 12 && bytes.compare(8, 4, "WEBP") == 0;
  return tiff || webp;
}

// A JPEG cut short: its last scan (start-of-scan marker FF DA) is not followed by the
// end-of-image marker FF D9. libjpeg then fills the missing rows with grey and OpenCV returns
// the image without a word. Inside a scan, 0xFF is followed only by 0x00 (stuffing) or a
// restart marker, so FF DA and FF D9 there are markers; an EXIF thumbnail's come before the
// main image's scan.
bool IsTruncatedJpeg(const std::string& bytes) {
  const auto byte = [&](size_t i) { return static_cast<unsigned char>(bytes[i]); };
  if (bytes.size() < 4 || byte(0) != 0xFF || byte(1) != 0xD8) return false;
  size_t last_scan = std::string::npos, last_end = std::string::npos;
  for (size_t i = 0; i + 1 < bytes.size(); ++i) {
    if (byte(i) != 0xFF) continue;
    if (byte(i + 1) == 0xDA) last_scan = i;
    if (byte(i + 1) == 0xD9) last_end = i;
  }
  if (last_scan == std::string::npos) return false;  // no scan: the decoder refuses it
  return last_end == std::string::npos || last_end < last_scan;
}

bool IsImageFile(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  static const std::set<std::string> kExtensions = {".jpg",  ".jpeg", ".png", ".bmp", ".tif",
                                                    ".tiff", ".webp", ".ppm", ".pgm", ".pnm"};
  return kExtensions.count(ext) > 0;
}

}  // namespace

std::vector<std::string> ListImages(const std::string& dir, const std::string& what) {
  namespace fs = std::filesystem;
  std::error_code ec;
  ETO_REQUIRE(fs::is_directory(dir, ec), "{} '{}' does not exist or is not a folder", what, dir);
  std::vector<std::string> names;
  const fs::path root = fs::path(dir).lexically_normal();
  fs::recursive_directory_iterator it(dir, fs::directory_options::skip_permission_denied, ec);
  ETO_REQUIRE(!ec, "cannot read {} '{}': {}", what, dir, ec.message());
  for (const fs::recursive_directory_iterator end; it != end; it.increment(ec)) {
    ETO_REQUIRE(!ec, "cannot read {} '{}': {}", what, dir, ec.message());
    if (!it->is_regular_file(ec) || !IsImageFile(it->path())) continue;
    // The name as listed, not its target's: a linked image keeps its own name.
    names.push_back(it->path().lexically_normal().lexically_relative(root).generic_string());
  }
  ETO_REQUIRE(!names.empty(),
              "{} '{}' holds no image (jpg, jpeg, png, bmp, tif, tiff, webp, ppm, pgm, pnm)", what,
              dir);
  std::sort(names.begin(), names.end());
  return names;
}

cv::Mat LoadImage(const std::string& path, int64_t max_pixels) {
  const std::string bytes = ReadFile(path, "image");
  ETO_REQUIRE(!bytes.empty(), "image '{}' is an empty file (0 bytes)", path);
  ETO_REQUIRE(!IsTruncatedJpeg(bytes),
              "image '{}' is a truncated JPEG (it ends before its end-of-image marker): the "
              "file was cut short; copy it again",
              path);
  const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
  cv::Mat image;
  try {
    // Any depth and colour layout, with the EXIF orientation applied.
    image = cv::imdecode(buffer, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
  } catch (const cv::Exception& e) {
    throw InvalidInput(fmt::format("image '{}' could not be decoded: {}", path, e.what()));
  }
  ETO_REQUIRE(!image.empty(),
              "image '{}' could not be decoded: it is corrupt or not in a format OpenCV reads",
              path);
  ETO_REQUIRE(static_cast<int64_t>(image.total()) <= max_pixels,
              "image '{}' has {}x{} pixels, more than the limit of {}", path, image.cols,
              image.rows, max_pixels);
  if (MayHaveAlpha(bytes)) {
    cv::Mat unchanged;
    try {
      unchanged = cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception&) {
    }
    // Only when no orientation change happened (alpha-capable formats rarely carry EXIF).
    if (unchanged.channels() == 4 && unchanged.size() == image.size()) image = unchanged;
  }
  return ToUint8(image);
}

void SaveImage(const std::string& path, const cv::Mat& image) {
  ETO_REQUIRE(!image.empty(), "refusing to write an empty image to '{}'", path);
  const std::string ext = std::filesystem::path(path).extension().string();
  ETO_REQUIRE(!ext.empty(), "output image '{}' needs an extension such as .png or .jpg", path);
  std::vector<uchar> encoded;
  bool ok = false;
  try {
    ok = cv::imencode(ext, image, encoded);
  } catch (const cv::Exception& e) {
    throw InvalidInput(fmt::format("cannot encode '{}': {}", path, e.what()));
  }
  ETO_REQUIRE(ok, "cannot encode '{}' as {}", path, ext);
  WriteFileAtomic(path, std::string(encoded.begin(), encoded.end()));
}

}  // namespace eto
