// Matches two images with eto's C++ API and fits a homography to the matches.
//   match_two_images IMAGE0 IMAGE1 [METHOD [MODEL.etow]]
#include <cstdio>
#include <exception>

#include "eto/geometry/homography.h"
#include "eto/io/image_io.h"
#include "eto/matching/factory.h"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s IMAGE0 IMAGE1 [METHOD [MODEL.etow]]\n", argv[0]);
    return 2;
  }
  try {
    eto::MatcherOptions options;
    if (argc > 3) options.method = argv[3];
    if (argc > 4) options.model_path = argv[4];
    auto matcher = eto::CreateMatcher(options);
    const eto::Matches m = matcher->Match(eto::LoadImage(argv[1]), eto::LoadImage(argv[2]));
    std::printf("%zu matches (%s)\n", m.size(), matcher->Name().c_str());
    const auto fit = eto::EstimateHomography(m.keypoints0, m.keypoints1, eto::HomographyOptions{});
    if (fit) std::printf("homography with %d inliers\n", fit->num_inliers);
    return 0;
  } catch (const eto::InvalidInput& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "internal error: %s\n", e.what());
    return 1;
  }
}
