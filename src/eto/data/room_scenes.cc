#include "eto/data/room_scenes.h"

#include <fmt/format.h>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <random>

#include "eto/data/colmap_model.h"
#include "eto/geometry/pose.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto::data {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// An axis-aligned box. Face f = 2 * axis + side (side 0: the face at lo[axis], 1: at hi).
struct Box {
  cv::Vec3d lo, hi;
};

// A face's texture: a photo (or its flattened copy) laid on the face at `texels` photo
// pixels per metre from an offset, mirrored beyond the photo's edges.
struct FaceTexture {
  cv::Mat image;  // CV_8UC3
  double texels = 200, offset_x = 0, offset_y = 0;
};

// The room is box 0 (seen from inside); faces of box b are 6 b .. 6 b + 5.
struct Scene {
  std::vector<Box> boxes;
  std::vector<FaceTexture> faces;
  cv::Vec3d light;
};

struct Hit {
  double t = kInf;  // ray parameter; with the ray's camera-frame direction (x, y, 1) the depth
  int face = -1;
};

Hit CastRay(const Scene& s, const cv::Vec3d& o, const cv::Vec3d& d) {
  Hit best;
  const Box& room = s.boxes[0];
  for (int a = 0; a < 3; ++a) {  // leaving the room
    if (std::abs(d[a]) < 1e-12) continue;
    const double t = ((d[a] > 0 ? room.hi[a] : room.lo[a]) - o[a]) / d[a];
    if (t < best.t) best = {t, 2 * a + (d[a] > 0 ? 1 : 0)};
  }
  for (size_t b = 1; b < s.boxes.size(); ++b) {  // entering a box (slabs)
    const Box& box = s.boxes[b];
    double t_in = -kInf, t_out = kInf;
    int face = -1;
    bool miss = false;
    for (int a = 0; a < 3 && !miss; ++a) {
      if (std::abs(d[a]) < 1e-12) {
        miss = o[a] < box.lo[a] || o[a] > box.hi[a];
        continue;
      }
      const double t0 = (box.lo[a] - o[a]) / d[a], t1 = (box.hi[a] - o[a]) / d[a];
      const double near = std::min(t0, t1), far = std::max(t0, t1);
      if (near > t_in) {
        t_in = near;
        face = 2 * a + (d[a] > 0 ? 0 : 1);
      }
      t_out = std::min(t_out, far);
    }
    if (!miss && face >= 0 && t_in <= t_out && t_in > 1e-6 && t_in < best.t)
      best = {t_in, static_cast<int>(6 * b) + face};
  }
  return best;
}

int Mirror(int i, int n) {
  const int period = 2 * n;
  i %= period;
  if (i < 0) i += period;
  return i < n ? i : period - 1 - i;
}

cv::Vec3f Sample(const cv::Mat& image, double x, double y) {
  const double fx = std::floor(x), fy = std::floor(y);
  const float ax = static_cast<float>(x - fx), ay = static_cast<float>(y - fy);
  const int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
  const int xa = Mirror(x0, image.cols), xb = Mirror(x0 + 1, image.cols);
  const int ya = Mirror(y0, image.rows), yb = Mirror(y0 + 1, image.rows);
  const auto at = [&](int r, int c) { return cv::Vec3f(image.at<cv::Vec3b>(r, c)); };
  return (1 - ay) * ((1 - ax) * at(ya, xa) + ax * at(ya, xb)) +
         ay * ((1 - ax) * at(yb, xa) + ax * at(yb, xb));
}

// The colour of surface point X on `face`: its texture, lit by the scene's point light
// (Lambertian, so the same from every view).
cv::Vec3f Shade(const Scene& s, int face, const cv::Vec3d& X) {
  const int b = face / 6, a = (face % 6) / 2, side = face % 2;
  const Box& box = s.boxes[b];
  cv::Vec3d n(0, 0, 0);
  // The room's faces look inwards, a box's outwards.
  n[a] = (b == 0) == (side == 0) ? 1.0 : -1.0;
  // Texture axes: walls run horizontally and hang upright (image y = down the wall).
  const int s_axis = a == 0 ? 1 : 0;
  const double u = X[s_axis] - box.lo[s_axis];
  const double v = a == 2 ? X[1] - box.lo[1] : box.hi[2] - X[2];
  const FaceTexture& tex = s.faces[face];
  const cv::Vec3f colour =
      Sample(tex.image, tex.offset_x + u * tex.texels, tex.offset_y + v * tex.texels);
  const cv::Vec3d to_light = s.light - X;
  const double dist = cv::norm(to_light);
  const double cosine = std::max(0.0, n.dot(to_light) / std::max(dist, 1e-9));
  const double shade = 0.35 + 0.8 * cosine / (1.0 + 0.06 * dist * dist);
  return colour * static_cast<float>(shade);
}

cv::Matx33d Rotation(const cv::Matx44d& P) {
  return {P(0, 0), P(0, 1), P(0, 2), P(1, 0), P(1, 1), P(1, 2), P(2, 0), P(2, 1), P(2, 2)};
}
cv::Vec3d Centre(const cv::Matx44d& P) { return {P(0, 3), P(1, 3), P(2, 3)}; }

RoomView RenderView(const Scene& s, const cv::Matx44d& pose, const cv::Matx33d& K,
                    const RoomOptions& o) {
  const cv::Matx33d R = Rotation(pose);
  const cv::Vec3d c = Centre(pose);
  const int ss = o.supersample;
  const auto ray = [&](double x, double y) {
    return R * cv::Vec3d((x - K(0, 2)) / K(0, 0), (y - K(1, 2)) / K(1, 1), 1.0);
  };
  RoomView view;
  view.cam_to_world = pose;
  view.depth.create(o.height, o.width, CV_32F);
  cv::Mat big(o.height * ss, o.width * ss, CV_32FC3);
  cv::parallel_for_(cv::Range(0, big.rows), [&](const cv::Range& rows) {
    for (int r = rows.start; r < rows.end; ++r) {
      // Sample (r, col) of the big image sits at output pixel (col + 0.5) / ss - 0.5.
      const double y = (r + 0.5) / ss - 0.5;
      for (int col = 0; col < big.cols; ++col) {
        const cv::Vec3d d = ray((col + 0.5) / ss - 0.5, y);
        const Hit h = CastRay(s, c, d);
        big.at<cv::Vec3f>(r, col) = Shade(s, h.face, c + h.t * d);
      }
    }
  });
  cv::parallel_for_(cv::Range(0, o.height), [&](const cv::Range& rows) {
    for (int r = rows.start; r < rows.end; ++r)
      for (int col = 0; col < o.width; ++col)
        view.depth.at<float>(r, col) = static_cast<float>(CastRay(s, c, ray(col, r)).t);
  });
  cv::Mat small;
  cv::resize(big, small, {o.width, o.height}, 0, 0, cv::INTER_AREA);
  small.convertTo(view.colour, CV_8UC3);
  return view;
}

// Camera-to-world pose at `centre` looking at `target` (z up in the world), turned by
// `roll` radians about its viewing direction.
cv::Matx44d LookAt(const cv::Vec3d& centre, const cv::Vec3d& target, double roll) {
  const cv::Vec3d f = cv::normalize(target - centre);
  cv::Vec3d right = f.cross(cv::Vec3d(0, 0, 1));
  right = cv::norm(right) < 1e-6 ? cv::Vec3d(1, 0, 0) : cv::normalize(right);
  const cv::Vec3d down = f.cross(right);
  const cv::Vec3d x = std::cos(roll) * right + std::sin(roll) * down;
  const cv::Vec3d y = -std::sin(roll) * right + std::cos(roll) * down;
  return {x[0], y[0], f[0], centre[0], x[1], y[1], f[1], centre[1],
          x[2], y[2], f[2], centre[2], 0,    0,    0,    1};
}

// The share of view a's pixels (on a grid) whose surface point view b sees unoccluded.
double Covisible(const RoomView& a, const RoomView& b, const cv::Matx33d& K) {
  const cv::Matx33d Ra = Rotation(a.cam_to_world), Rb = Rotation(b.cam_to_world);
  const cv::Vec3d ca = Centre(a.cam_to_world), cb = Centre(b.cam_to_world);
  const int step = std::max(4, a.depth.cols / 40);
  int seen = 0, total = 0;
  for (int r = step / 2; r < a.depth.rows; r += step) {
    for (int col = step / 2; col < a.depth.cols; col += step) {
      ++total;
      const double z = a.depth.at<float>(r, col);
      const cv::Vec3d X =
          ca + Ra * cv::Vec3d(z * (col - K(0, 2)) / K(0, 0), z * (r - K(1, 2)) / K(1, 1), z);
      const cv::Vec3d Xb = Rb.t() * (X - cb);
      if (Xb[2] < 0.05) continue;
      const int u = static_cast<int>(std::lround(K(0, 0) * Xb[0] / Xb[2] + K(0, 2)));
      const int v = static_cast<int>(std::lround(K(1, 1) * Xb[1] / Xb[2] + K(1, 2)));
      if (u < 0 || v < 0 || u >= b.depth.cols || v >= b.depth.rows) continue;
      if (std::abs(b.depth.at<float>(v, u) - Xb[2]) < 0.03 * Xb[2]) ++seen;
    }
  }
  return total ? static_cast<double>(seen) / total : 0.0;
}

bool Inside(const Box& box, const cv::Vec3d& p, double margin) {
  for (int a = 0; a < 3; ++a)
    if (p[a] < box.lo[a] - margin || p[a] > box.hi[a] + margin) return false;
  return true;
}

}  // namespace

void RoomOptions::Check() const {
  ETO_REQUIRE(width >= 32 && height >= 32 && width <= 4096 && height <= 4096,
              "room views must be 32..4096 px a side, got {}x{}", width, height);
  ETO_REQUIRE(focal_ratio > 0.1 && focal_ratio < 10,
              "room focal_ratio must be in (0.1, 10), got {}", focal_ratio);
  ETO_REQUIRE(views >= 2 && views <= 100, "a room needs 2..100 views, got {}", views);
  ETO_REQUIRE(pairs_per_room >= 1, "pairs_per_room must be >= 1, got {}", pairs_per_room);
  ETO_REQUIRE(min_overlap >= 0 && min_overlap < max_overlap && max_overlap <= 1,
              "room overlaps need 0 <= min_overlap < max_overlap <= 1, got {} and {}", min_overlap,
              max_overlap);
  ETO_REQUIRE(side_min >= 2 && side_min <= side_max,
              "room sides need 2 <= side_min <= side_max, got {} and {}", side_min, side_max);
  ETO_REQUIRE(height_min >= 2 && height_min <= height_max,
              "room heights need 2 <= height_min <= height_max, got {} and {}", height_min,
              height_max);
  ETO_REQUIRE(boxes_min >= 0 && boxes_min <= boxes_max && boxes_max <= 50,
              "room boxes need 0 <= boxes_min <= boxes_max <= 50, got {} and {}", boxes_min,
              boxes_max);
  ETO_REQUIRE(box_min > 0.05 && box_min <= box_max && box_max < side_min / 2,
              "box sides need 0.05 < box_min <= box_max < side_min / 2, got {} and {}", box_min,
              box_max);
  ETO_REQUIRE(texels_min > 1 && texels_min <= texels_max,
              "texels need 1 < texels_min <= texels_max, got {} and {}", texels_min, texels_max);
  ETO_REQUIRE(plain_share >= 0 && plain_share <= 1, "plain_share must be in [0, 1], got {}",
              plain_share);
  ETO_REQUIRE(supersample >= 1 && supersample <= 4, "supersample must be 1..4, got {}",
              supersample);
  ETO_REQUIRE(defocus_max >= 0 && defocus_max <= 20, "defocus_max must be in [0, 20] px, got {}",
              defocus_max);
  ETO_REQUIRE(motion_blur_max >= 0 && motion_blur_max <= 60,
              "motion_blur_max must be in [0, 60] px, got {}", motion_blur_max);
  ETO_REQUIRE(noise_max >= 0 && noise_max <= 50, "noise_max must be in [0, 50], got {}", noise_max);
}

namespace {

// A view as a handheld camera records it: defocus, motion blur along one direction, noise
// (RoomOptions' degradations, drawn from `rng`).
void DegradeView(cv::Mat& colour, std::mt19937_64& rng, const RoomOptions& o) {
  const auto uniform = [&](double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(rng);
  };
  const double sigma = uniform(0, o.defocus_max), length = uniform(0, o.motion_blur_max);
  const double angle = uniform(0, M_PI), noise = uniform(0, o.noise_max);
  cv::Mat f;
  colour.convertTo(f, CV_32FC3);
  if (sigma > 0.3) cv::GaussianBlur(f, f, {0, 0}, sigma, sigma, cv::BORDER_REFLECT);
  if (length > 1.0) {
    // A line of `length` px through the kernel's centre, drawn with sub-pixel weights.
    const int half = static_cast<int>(std::ceil(length / 2));
    cv::Mat kernel = cv::Mat::zeros(2 * half + 1, 2 * half + 1, CV_32F);
    const int steps = static_cast<int>(std::ceil(length * 4));
    for (int k = 0; k <= steps; ++k) {
      const double t = (static_cast<double>(k) / steps - 0.5) * length;
      const double x = half + t * std::cos(angle), y = half + t * std::sin(angle);
      const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
      const double ax = x - x0, ay = y - y0;
      for (int dy = 0; dy <= 1; ++dy)
        for (int dx = 0; dx <= 1; ++dx) {
          const int xx = std::min(x0 + dx, 2 * half), yy = std::min(y0 + dy, 2 * half);
          kernel.at<float>(yy, xx) += static_cast<float>((dx ? ax : 1 - ax) * (dy ? ay : 1 - ay));
        }
    }
    kernel /= cv::sum(kernel)[0];
    cv::filter2D(f, f, -1, kernel, {-1, -1}, 0, cv::BORDER_REFLECT);
  }
  if (noise > 0) {
    cv::Mat n(f.size(), f.type());
    cv::RNG normal(rng());  // a local generator seeded from this view's stream
    normal.fill(n, cv::RNG::NORMAL, cv::Scalar::all(0), cv::Scalar::all(noise));
    f += n;
  }
  f.convertTo(colour, CV_8UC3);  // saturating
}

}  // namespace

RoomScene RenderRoom(const std::vector<cv::Mat>& photos, int64_t index, const RoomOptions& o) {
  o.Check();
  ETO_REQUIRE(!photos.empty(), "rooms need at least one photo to texture them");
  std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(index) * 7919 + 1);
  const auto uniform = [&](double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(rng);
  };
  Scene s;
  const cv::Vec3d room(uniform(o.side_min, o.side_max), uniform(o.side_min, o.side_max),
                       uniform(o.height_min, o.height_max));
  s.boxes.push_back({cv::Vec3d(0, 0, 0), room});
  const int n_boxes = std::uniform_int_distribution<int>(o.boxes_min, o.boxes_max)(rng);
  for (int b = 0; b < n_boxes; ++b) {
    cv::Vec3d size(uniform(o.box_min, o.box_max), uniform(o.box_min, o.box_max),
                   uniform(o.box_min, std::max(o.box_min, std::min(o.box_max, room[2] - 1.0))));
    cv::Vec3d lo(uniform(0.05, room[0] - size[0] - 0.05), uniform(0.05, room[1] - size[1] - 0.05),
                 0.0);
    if (uniform(0, 1) < 0.3) lo[2] = uniform(0.6, std::max(0.61, room[2] - size[2] - 0.3));
    s.boxes.push_back({lo, lo + size});
  }
  for (size_t f = 0; f < 6 * s.boxes.size(); ++f) {
    FaceTexture t;
    const cv::Mat& photo = photos[std::uniform_int_distribution<size_t>(0, photos.size() - 1)(rng)];
    ETO_REQUIRE(!photo.empty() && photo.depth() == CV_8U &&
                    (photo.channels() == 1 || photo.channels() == 3),
                "room photos must be 8-bit with 1 or 3 channels");
    if (photo.channels() == 1)
      cv::cvtColor(photo, t.image, cv::COLOR_GRAY2BGR);
    else
      t.image = photo;
    if (uniform(0, 1) < o.plain_share) {  // a blank wall: blurred and faded
      cv::Mat blurred;
      cv::GaussianBlur(t.image, blurred, {0, 0}, 0.04 * std::min(photo.cols, photo.rows) + 2);
      const cv::Scalar mean = cv::mean(blurred);
      cv::addWeighted(blurred, 0.3, cv::Mat(blurred.size(), blurred.type(), mean), 0.7, 0, t.image);
    }
    t.texels = uniform(o.texels_min, o.texels_max);
    t.offset_x = uniform(0, 2.0 * photo.cols);
    t.offset_y = uniform(0, 2.0 * photo.rows);
    s.faces.push_back(std::move(t));
  }
  const auto free_point = [&](double z_lo, double z_hi, double margin) {
    for (int tries = 0; tries < 200; ++tries) {
      const cv::Vec3d p(uniform(0.3, room[0] - 0.3), uniform(0.3, room[1] - 0.3),
                        uniform(z_lo, z_hi));
      bool free = true;
      for (size_t b = 1; b < s.boxes.size() && free; ++b) free = !Inside(s.boxes[b], p, margin);
      if (free) return p;
    }
    return cv::Vec3d(room[0] / 2, room[1] / 2, z_hi);  // boxes everywhere: the room's middle
  };
  s.light = free_point(room[2] - 0.4, room[2] - 0.2, 0.1);

  RoomScene out;
  const double focal = o.focal_ratio * o.width;
  out.K = {focal, 0, (o.width - 1) / 2.0, 0, focal, (o.height - 1) / 2.0, 0, 0, 1};
  const cv::Vec3d target(uniform(0.5, room[0] - 0.5), uniform(0.5, room[1] - 0.5),
                         uniform(0.3, 1.6));
  std::normal_distribution<double> jitter(0.0, 0.3), roll(0.0, 6.0 * M_PI / 180.0);
  for (int v = 0; v < o.views; ++v) {
    cv::Vec3d centre = free_point(1.0, std::min(2.0, room[2] - 0.3), 0.3);
    for (int tries = 0; tries < 50 && cv::norm(centre - target) < 1.2; ++tries)
      centre = free_point(1.0, std::min(2.0, room[2] - 0.3), 0.3);
    const cv::Vec3d look = target + cv::Vec3d(jitter(rng), jitter(rng), jitter(rng));
    const double r = std::clamp(roll(rng), -0.25, 0.25);
    out.views.push_back(RenderView(s, LookAt(centre, look, r), out.K, o));
  }
  if (o.defocus_max > 0 || o.motion_blur_max > 0 || o.noise_max > 0) {
    for (size_t v = 0; v < out.views.size(); ++v) {
      std::mt19937_64 camera(o.seed * 0x2545F4914F6CDD1Dull +
                             static_cast<uint64_t>(index) * 104729 + v * 31 + 7);
      DegradeView(out.views[v].colour, camera, o);
    }
  }
  std::vector<std::pair<int, int>> candidates;
  std::vector<double> overlaps;
  for (int i = 0; i < o.views; ++i) {
    for (int j = i + 1; j < o.views; ++j) {
      const double ov = std::min(Covisible(out.views[i], out.views[j], out.K),
                                 Covisible(out.views[j], out.views[i], out.K));
      if (ov >= o.min_overlap && ov <= o.max_overlap) {
        candidates.emplace_back(i, j);
        overlaps.push_back(ov);
      }
    }
  }
  std::vector<size_t> order(candidates.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::shuffle(order.begin(), order.end(), rng);
  order.resize(std::min<size_t>(order.size(), o.pairs_per_room));
  std::sort(order.begin(), order.end());
  for (size_t k : order) {
    out.pairs.push_back(candidates[k]);
    out.overlaps.push_back(overlaps[k]);
  }
  return out;
}

int WriteRooms(const std::vector<cv::Mat>& photos, const std::string& root, int64_t first,
               int64_t count, const RoomOptions& o,
               const std::function<void(int64_t, int)>& progress) {
  o.Check();
  ETO_REQUIRE(first >= 0 && count >= 1, "rooms: need first >= 0 and count >= 1");
  std::string list,
      gt_list = "# image0 image1 rot0 rot1 K0[9] K1[9] T_0to1[16] (row-major; X1 = R X0 + t)\n";
  int pairs = 0;
  const auto matrix_text = [](const double* v, int n) {
    std::string s;
    for (int k = 0; k < n; ++k) s += fmt::format("{}{:.9g}", k ? " " : "", v[k]);
    return s;
  };
  for (int64_t r = first; r < first + count; ++r) {
    const RoomScene scene = RenderRoom(photos, r, o);
    const std::string name = fmt::format("room_{:05d}", r), dir = root + "/" + name;
    for (const char* sub : {"color", "depth", "pose", "intrinsic"})
      std::filesystem::create_directories(dir + "/" + sub);
    cv::Matx44d K4 = cv::Matx44d::eye();
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) K4(i, j) = scene.K(i, j);
    WriteFileAtomic(dir + "/intrinsic/intrinsic_color.txt", matrix_text(K4.val, 16) + "\n");
    for (size_t v = 0; v < scene.views.size(); ++v) {
      const RoomView& view = scene.views[v];
      const std::string frame = fmt::format("{:02d}", v);
      const std::string colour = dir + "/color/" + frame + ".jpg";
      ETO_REQUIRE(cv::imwrite(colour, view.colour, {cv::IMWRITE_JPEG_QUALITY, 92}),
                  "could not write {}", colour);
      cv::Mat mm;
      view.depth.convertTo(mm, CV_16U, 1000.0);
      const std::string depth = dir + "/depth/" + frame + ".png";
      ETO_REQUIRE(cv::imwrite(depth, mm), "could not write {}", depth);
      WriteFileAtomic(dir + "/pose/" + frame + ".txt",
                      matrix_text(view.cam_to_world.val, 16) + "\n");
    }
    // The room as a COLMAP model of known cameras and poses (no points): the input of
    // COLMAP's point_triangulator, and a scene of `eto eval pose --scenes`.
    ColmapModel model;
    model.cameras[1] = {1,
                        "PINHOLE",
                        o.width,
                        o.height,
                        {scene.K(0, 0), scene.K(1, 1), scene.K(0, 2), scene.K(1, 2)}};
    for (size_t v = 0; v < scene.views.size(); ++v) {
      const cv::Matx44d& T = scene.views[v].cam_to_world;
      const cv::Matx33d R_cw(T(0, 0), T(0, 1), T(0, 2), T(1, 0), T(1, 1), T(1, 2), T(2, 0), T(2, 1),
                             T(2, 2));
      const cv::Matx33d R = R_cw.t();  // world to camera
      ColmapImage im;
      im.id = static_cast<int>(v) + 1;
      im.q = RotationToQuaternion(R);
      im.t = -(R * cv::Vec3d(T(0, 3), T(1, 3), T(2, 3)));
      im.camera_id = 1;
      im.name = fmt::format("color/{:02d}.jpg", v);
      model.images[im.id] = im;
    }
    WriteColmapModelText(model, dir + "/sparse");
    std::string room_pairs;
    for (const auto& [i, j] : scene.pairs)
      room_pairs += fmt::format("color/{:02d}.jpg color/{:02d}.jpg\n", i, j);
    WriteFileAtomic(dir + "/pairs.txt", room_pairs);
    for (const auto& [i, j] : scene.pairs) {
      list += fmt::format("{} {:02d} {:02d}\n", name, i, j);
      const cv::Matx44d T =
          CameraToCamera(scene.views[i].cam_to_world, scene.views[j].cam_to_world);
      gt_list += fmt::format("{0}/color/{1:02d}.jpg {0}/color/{2:02d}.jpg 0 0 {3} {3} {4}\n", name,
                             i, j, matrix_text(scene.K.val, 9), matrix_text(T.val, 16));
      ++pairs;
    }
    if (progress) progress(r - first + 1, pairs);
  }
  WriteFileAtomic(root + "/pairs.txt", list);
  WriteFileAtomic(root + "/pairs_with_gt.txt", gt_list);
  return pairs;
}

}  // namespace eto::data
