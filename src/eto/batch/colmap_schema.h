// The tables of a COLMAP 3.8 database (as `colmap database_creator` makes them), and the
// conventions of their contents.
#pragma once

#include <cstdint>
#include <utility>

namespace eto::batch {

inline constexpr const char* kColmapSchema = R"sql(
CREATE TABLE IF NOT EXISTS cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
    model INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB,
    prior_focal_length INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
    name TEXT NOT NULL UNIQUE, camera_id INTEGER NOT NULL, prior_qw REAL, prior_qx REAL,
    prior_qy REAL, prior_qz REAL, prior_tx REAL, prior_ty REAL, prior_tz REAL,
    CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
    FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);
CREATE TABLE IF NOT EXISTS keypoints (image_id INTEGER PRIMARY KEY NOT NULL,
    rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
    FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS descriptors (image_id INTEGER PRIMARY KEY NOT NULL,
    rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
    FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS matches (pair_id INTEGER PRIMARY KEY NOT NULL,
    rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB);
CREATE TABLE IF NOT EXISTS two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL,
    rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL,
    F BLOB, E BLOB, H BLOB, qvec BLOB, tvec BLOB);
)sql";

// COLMAP's camera model ids (colmap/src/base/camera_models.h).
inline constexpr int kColmapSimpleRadial = 2;
// TwoViewGeometry::ConfigurationType: a fundamental matrix (uncalibrated).
inline constexpr int kColmapUncalibrated = 3;
// COLMAP puts the centre of the top-left pixel at (0.5, 0.5); eto puts it at (0, 0).
inline constexpr double kColmapPixelOffset = 0.5;

// COLMAP's pair id: image ids ordered, id1 * 2147483647 + id2.
inline int64_t ColmapPairId(int64_t id1, int64_t id2) {
  return id1 < id2 ? id1 * 2147483647 + id2 : id2 * 2147483647 + id1;
}

// The two image ids of a pair id, the lower first.
inline std::pair<int64_t, int64_t> ColmapPairImages(int64_t pair_id) {
  return {pair_id / 2147483647, pair_id % 2147483647};
}

}  // namespace eto::batch
