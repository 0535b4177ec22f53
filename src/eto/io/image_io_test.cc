#include "eto/io/image_io.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>
#include <random>

#include "eto/testing/mutate.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto {
namespace {

// Asserts that loading `path` throws InvalidInput whose message names the file.
void ExpectLoadError(const std::string& path, const std::string& fragment) {
  try {
    LoadImage(path);
    FAIL() << "expected an error for " << path;
  } catch (const InvalidInput& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find(fragment), std::string::npos) << msg;
  }
}

TEST(LoadImage, MissingEmptyCorruptAndDirectoryGiveClearErrors) {
  const std::string dir = testing::ScratchDir();
  ExpectLoadError(dir + "/missing.png", "does not exist");
  WriteFileAtomic(dir + "/empty.png", "");
  ExpectLoadError(dir + "/empty.png", "empty file");
  WriteFileAtomic(dir + "/text.jpg", "this is not an image at all");
  ExpectLoadError(dir + "/text.jpg", "could not be decoded");
  // A truncated PNG: the real header, then nothing.
  std::vector<uchar> png;
  cv::imencode(".png", testing::MakeTexturedImage({64, 48}, 1), png);
  WriteFileAtomic(dir + "/truncated.png", std::string(png.begin(), png.begin() + 40));
  ExpectLoadError(dir + "/truncated.png", "could not be decoded");
  ExpectLoadError(dir, "is a directory");
}

// A JPEG cut short decodes with grey rows in OpenCV: refused, at any cut; a whole one, or one
// with bytes after its end marker (some cameras append data), loads.
TEST(LoadImage, RefusesTruncatedJpegs) {
  const std::string dir = testing::ScratchDir();
  std::vector<uchar> jpg;
  cv::imencode(".jpg", testing::MakeTexturedImage({320, 240}, 4), jpg);
  const std::string whole(jpg.begin(), jpg.end());
  for (const double cut : {0.1, 0.5, 0.9, 0.999}) {
    const std::string path = fmt::format("{}/cut{}.jpg", dir, cut);
    WriteFileAtomic(path, whole.substr(0, static_cast<size_t>(cut * whole.size())));
    ExpectLoadError(path, "truncated JPEG");
  }
  WriteFileAtomic(dir + "/whole.jpg", whole);
  EXPECT_EQ(LoadImage(dir + "/whole.jpg").size(), cv::Size(320, 240));
  WriteFileAtomic(dir + "/trailer.jpg", whole + std::string(100, '\x42'));
  EXPECT_EQ(LoadImage(dir + "/trailer.jpg").size(), cv::Size(320, 240));
}

TEST(LoadImage, ReadsGray16BitAlphaAndColour) {
  const std::string dir = testing::ScratchDir();
  const cv::Mat colour = testing::MakeTexturedImage({80, 60}, 2);
  cv::imwrite(dir + "/c.png", colour);
  const cv::Mat c = LoadImage(dir + "/c.png");
  EXPECT_EQ(c.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(c, colour, cv::NORM_INF), 0.0);

  cv::Mat g16(60, 80, CV_16U, cv::Scalar(40000));
  cv::imwrite(dir + "/g16.png", g16);
  const cv::Mat g = LoadImage(dir + "/g16.png");
  EXPECT_EQ(g.type(), CV_8UC1);
  EXPECT_EQ(g.at<uchar>(5, 5), cvRound(40000 * 255.0 / 65535.0));

  cv::Mat rgba(60, 80, CV_8UC4, cv::Scalar(10, 20, 30, 255));
  rgba(cv::Rect(0, 0, 10, 10)).setTo(cv::Scalar(10, 20, 30, 0));
  cv::imwrite(dir + "/a.png", rgba);
  const cv::Mat a = LoadImage(dir + "/a.png");
  EXPECT_EQ(a.type(), CV_8UC3);
  EXPECT_EQ(a.at<cv::Vec3b>(2, 2), cv::Vec3b(0, 0, 0));
  EXPECT_EQ(a.at<cv::Vec3b>(30, 30), cv::Vec3b(10, 20, 30));
}

TEST(LoadImage, LimitsPixelCount) {
  const std::string dir = testing::ScratchDir();
  cv::imwrite(dir + "/big.png", cv::Mat(100, 100, CV_8U, cv::Scalar(1)));
  EXPECT_THROW(LoadImage(dir + "/big.png", 5000), InvalidInput);
  EXPECT_NO_THROW(LoadImage(dir + "/big.png", 10000));
}

// A JPEG with an EXIF APP1 segment whose orientation tag is 6 ("rotate 90 clockwise").
std::string JpegWithOrientation(const cv::Mat& image, uint16_t orientation) {
  std::vector<uchar> jpg;
  cv::imencode(".jpg", image, jpg);
  const unsigned char tiff[] = {'I',
                                'I',
                                42,
                                0,
                                8,
                                0,
                                0,
                                0,  // little-endian header, IFD at 8
                                1,
                                0,  // one entry
                                0x12,
                                0x01,
                                3,
                                0,
                                1,
                                0,
                                0,
                                0,  // tag 0x0112, SHORT, count 1
                                static_cast<unsigned char>(orientation),
                                0,
                                0,
                                0,
                                0,
                                0,
                                0,
                                0};  // no next IFD
  std::string app1 =
      std::string("Exif\0\0", 6) + std::string(reinterpret_cast<const char*>(tiff), sizeof(tiff));
  const size_t len = app1.size() + 2;
  std::string segment = {'\xff', '\xe1', static_cast<char>(len >> 8),
                         static_cast<char>(len & 0xff)};
  segment += app1;
  std::string bytes(jpg.begin(), jpg.end());
  bytes.insert(2, segment);  // right after SOI
  return bytes;
}

TEST(LoadImage, AppliesExifOrientation) {
  const std::string dir = testing::ScratchDir();
  cv::Mat image(40, 100, CV_8UC3, cv::Scalar::all(0));
  image(cv::Rect(0, 0, 20, 40)).setTo(cv::Scalar::all(255));  // bright left edge
  WriteFileAtomic(dir + "/rot.jpg", JpegWithOrientation(image, 6));
  const cv::Mat loaded = LoadImage(dir + "/rot.jpg");
  ASSERT_EQ(loaded.size(), cv::Size(40, 100));  // rotated: width and height swap
  // Rotating 90 degrees clockwise moves the left edge to the top.
  EXPECT_GT(loaded.at<cv::Vec3b>(5, 20)[0], 200);
  EXPECT_LT(loaded.at<cv::Vec3b>(95, 20)[0], 50);
}

TEST(SaveImage, WritesAtomicallyAndReportsBadPaths) {
  const std::string dir = testing::ScratchDir();
  const cv::Mat image = testing::MakeTexturedImage({32, 32}, 3);
  SaveImage(dir + "/out.png", image);
  EXPECT_EQ(cv::norm(LoadImage(dir + "/out.png"), image, cv::NORM_INF), 0.0);
  EXPECT_THROW(SaveImage(dir + "/missing/out.png", image), InvalidInput);
  EXPECT_THROW(SaveImage(dir + "/noext", image), InvalidInput);
  EXPECT_THROW(SaveImage(dir + "/out.png", cv::Mat()), InvalidInput);
}

TEST(ListImages, RecursiveSortedAndErrors) {
  const std::string dir = testing::ScratchDir();
  std::filesystem::create_directories(dir + "/sub");
  for (const char* n : {"b.JPG", "a.png", "sub/c.tif", "notes.txt"})
    WriteFileAtomic(dir + "/" + n, "x");
  EXPECT_EQ(ListImages(dir), (std::vector<std::string>{"a.png", "b.JPG", "sub/c.tif"}));
  EXPECT_EQ(ListImages(dir + "/"), ListImages(dir));
  EXPECT_EQ(ListImages(dir + "/./sub/.."), ListImages(dir));
  // Linked images keep their own names (not their targets'); a dangling link is no image.
  std::filesystem::create_directories(dir + "/links");
  std::filesystem::create_symlink(dir + "/a.png", dir + "/links/x.png");
  std::filesystem::create_symlink("../sub/c.tif", dir + "/links/y.tif");
  std::filesystem::create_symlink(dir + "/gone.png", dir + "/links/z.png");
  EXPECT_EQ(ListImages(dir + "/links"), (std::vector<std::string>{"x.png", "y.tif"}));
  std::filesystem::remove_all(dir + "/links");
  EXPECT_THROW(ListImages(dir + "/missing"), InvalidInput);
  EXPECT_THROW(ListImages(dir + "/sub/c.tif"), InvalidInput);
  std::filesystem::create_directories(dir + "/empty");
  EXPECT_THROW(ListImages(dir + "/empty"), InvalidInput);
}

// Thousands of mutated files of every format through the loader: each one loads as an
// 8-bit image or fails with InvalidInput naming the file; nothing crashes or hangs.
TEST(LoadImage, SurvivesThousandsOfMutatedFiles) {
  const std::string dir = testing::ScratchDir();
  const cv::Mat colour = testing::MakeTexturedImage({48, 40}, 3);
  cv::Mat gray16, rgba;
  cv::cvtColor(colour, gray16, cv::COLOR_BGR2GRAY);
  gray16.convertTo(gray16, CV_16U, 257);
  cv::cvtColor(colour, rgba, cv::COLOR_BGR2BGRA);
  std::vector<std::pair<std::string, std::string>> seeds;  // extension, bytes
  for (const auto& [ext, image] : std::vector<std::pair<std::string, cv::Mat>>{{".png", colour},
                                                                               {".jpg", colour},
                                                                               {".bmp", colour},
                                                                               {".tif", colour},
                                                                               {".webp", colour},
                                                                               {".pgm", gray16},
                                                                               {".png", gray16},
                                                                               {".png", rgba}}) {
    std::vector<uchar> bytes;
    ASSERT_TRUE(cv::imencode(ext, image, bytes)) << ext;
    seeds.emplace_back(ext, std::string(bytes.begin(), bytes.end()));
  }
  std::mt19937 rng(7);
  int loaded = 0, rejected = 0;
  for (int i = 0; i < 2400; ++i) {
    const auto& [ext, bytes] = seeds[i % seeds.size()];
    const std::string path = dir + "/fuzz" + ext;
    WriteFileAtomic(path, testing::Mutate(bytes, rng, 64));
    try {
      const cv::Mat m = LoadImage(path);
      ASSERT_FALSE(m.empty());
      ASSERT_EQ(m.depth(), CV_8U);
      ASSERT_TRUE(m.channels() == 1 || m.channels() == 3);
      ++loaded;
    } catch (const InvalidInput& e) {
      ASSERT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      ++rejected;
    }
  }
  EXPECT_GT(loaded, 100);
  EXPECT_GT(rejected, 100);
}

}  // namespace
}  // namespace eto
