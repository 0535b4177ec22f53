// Loading images from disk.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace eto {

// Loads any image OpenCV can decode (PNG, JPEG, PPM/PGM, TIFF, WebP, BMP, ...), honouring
// the EXIF orientation, and returns it as 8-bit grayscale or 8-bit BGR (see ToUint8 for how
// 16-bit, float and alpha images are converted). Throws InvalidInput naming the file when it
// is missing, unreadable, empty, not an image, or larger than max_pixels.
cv::Mat LoadImage(const std::string& path, int64_t max_pixels = int64_t{1} << 30);

// Writes an image atomically (a temporary file in the same folder, then a rename), so a
// reader never sees a half-written file. Throws InvalidInput when the folder is unwritable.
void SaveImage(const std::string& path, const cv::Mat& image);

// The image files under `dir` (recursively; extensions jpg, jpeg, png, bmp, tif, tiff, webp,
// ppm, pgm, pnm, any case), as sorted relative names with '/' separators. `what` names the
// folder in errors ("images folder", "photo folder"). Throws InvalidInput when `dir` is not
// a readable folder or holds no image.
std::vector<std::string> ListImages(const std::string& dir,
                                    const std::string& what = "images folder");

}  // namespace eto
