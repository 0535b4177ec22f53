// Readers for the evaluation pair lists.
//
// Both formats: one pair per line, tokens separated by whitespace; blank lines and lines
// starting with '#' are ignored. Image paths are relative to `image_root` (default: the
// folder holding the pairs file) unless absolute. A malformed line throws InvalidInput
// naming the file and line.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <utility>
#include <vector>

namespace eto {

// `image0 image1 H00 H01 H02 H10 H11 H12 H20 H21 H22 [group]` with x1 ~ H x0 in pixels.
// H is stored as read (it need not be normalised). Without a group token the group is
// the first folder of image0's relative path, or "all".
struct HomographyPair {
  std::string image0, image1;  // resolved paths
  std::string name0, name1;    // as written in the file
  cv::Matx33d H;
  std::string group;
};

// SuperGlue's 38-token format: `name0 name1 rot0 rot1 K0[9] K1[9] T_0to1[16]`, row-major;
// T_0to1 maps camera-0 to camera-1 coordinates (X1 = R X0 + t). K is for the image as stored.
// rot0/rot1 (multiples of 90 degrees that SuperGlue applied to upright the images) are
// recorded but not applied: eto matches the images as stored, for which K and T are given,
// so the evaluation stays consistent.
struct PosePair {
  std::string image0, image1;
  std::string name0, name1;
  int rot0 = 0, rot1 = 0;
  cv::Matx33d K0, K1;
  cv::Matx33d R;
  cv::Vec3d t;
};

// The first two tokens of each line: image names as written (further tokens are ignored, so
// homography and pose lists, COLMAP's and hloc's pair files all fit).
std::vector<std::pair<std::string, std::string>> ReadNamePairs(const std::string& path);
// The same names resolved as image paths (relative to `image_root`, as above).
std::vector<std::pair<std::string, std::string>> ReadImagePairs(const std::string& path,
                                                                const std::string& image_root = "");

std::vector<HomographyPair> ReadHomographyPairs(const std::string& path,
                                                const std::string& image_root = "");
std::vector<PosePair> ReadPosePairs(const std::string& path, const std::string& image_root = "");

}  // namespace eto
