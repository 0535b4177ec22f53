#!/usr/bin/env python3
"""How close a match-pairs database's matches lie to the scene's own epipolar geometry.

Reads a posed scene's model (SCENE/sparse/cameras.txt and images.txt: PINHOLE cameras,
world-to-camera poses, OpenCV pixels, as ../shared/data/posed holds them) and one or more
databases of the scene's images (`eto match-pairs`, or COLMAP's own), and prints for each the
Sampson distance (px) of its matches to the true fundamental matrices: median, 75th and 90th
percentile and the share under 1 px and under 4 px, for eto's raw matches (table eto_pairs),
for COLMAP's `matches` (at their keypoints' positions, so after merging and the keypoint
budget) and for the verified `two_view_geometries`. Image names are matched to the model's by
their last path component.

  scripts/match-precision.py SCENE_DIR DATABASE [DATABASE ...]
"""
import math
import os
import sqlite3
import struct
import sys

import colmap_tables


def quaternion_matrix(qw, qx, qy, qz):
    return [[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
            [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
            [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]]


def mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def read_model(scene):
    """{image name: (R, t, [fx, fy, cx, cy])} of the scene's model (OpenCV pixels)."""
    cameras = {}
    for line in open(os.path.join(scene, "sparse", "cameras.txt")):
        p = line.split()
        if p and not p[0].startswith("#"):
            cameras[int(p[0])] = [float(v) for v in p[4:8]]
    poses = {}
    for line in open(os.path.join(scene, "sparse", "images.txt")):
        p = line.split()
        if len(p) >= 10 and not p[0].startswith("#") and "." in p[9]:
            R = quaternion_matrix(*map(float, p[1:5]))
            poses[os.path.basename(p[9])] = (R, [float(v) for v in p[5:8]], cameras[int(p[8])])
    return poses


def fundamental(pose0, pose1):
    """F with x1^T F x0 = 0, pixels of image 0 and image 1."""
    (R0, t0, c0), (R1, t1, c1) = pose0, pose1
    R = mul(R1, transpose(R0))
    t = [t1[i] - sum(R[i][k] * t0[k] for k in range(3)) for i in range(3)]
    tx = [[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]

    def k_inv(c):
        fx, fy, cx, cy = c
        return [[1 / fx, 0, -cx / fx], [0, 1 / fy, -cy / fy], [0, 0, 1]]
    return mul(mul(transpose(k_inv(c1)), mul(tx, R)), k_inv(c0))


def sampson(F, x0, y0, x1, y1):
    Fx = [F[r][0] * x0 + F[r][1] * y0 + F[r][2] for r in range(3)]
    Ftx = [F[0][r] * x1 + F[1][r] * y1 + F[2][r] for r in range(3)]
    e = x1 * Fx[0] + y1 * Fx[1] + Fx[2]
    d = Fx[0] ** 2 + Fx[1] ** 2 + Ftx[0] ** 2 + Ftx[1] ** 2
    return math.sqrt(e * e / d) if d > 0 else 0.0


def summary(name, errors):
    if not errors:
        return f"  {name}: none"
    e = sorted(errors)
    n = len(e)
    q = lambda f: e[min(n - 1, int(f * n))]
    return (f"  {name}: {n} matches, Sampson px median {q(0.5):.2f}, 75th {q(0.75):.2f}, "
            f"90th {q(0.9):.2f}; under 1 px {sum(x < 1 for x in e) / n:.1%}, "
            f"under 4 px {sum(x < 4 for x in e) / n:.1%}")


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    poses = read_model(sys.argv[1])
    for path in sys.argv[2:]:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        print(path)
        if "eto_pairs" in tables:
            errors = []
            for n0, n1, rows, data in db.execute("SELECT name0, name1, rows, data FROM eto_pairs"):
                a, b = os.path.basename(n0), os.path.basename(n1)
                if a not in poses or b not in poses or not rows:
                    continue
                F = fundamental(poses[a], poses[b])
                v = struct.unpack(f"<{rows * 5}f", data)
                errors += [sampson(F, *v[5 * i:5 * i + 4]) for i in range(rows)]
            print(summary("eto's matches", errors))
        names = {i: os.path.basename(n) for i, n in db.execute("SELECT image_id, name FROM images")}
        keypoints = colmap_tables.keypoints(db)
        for table in ("matches", "two_view_geometries"):
            errors = []
            for _, id0, id1, matches in colmap_tables.pair_rows(db, table):
                a, b = names[id0], names[id1]
                if a not in poses or b not in poses:
                    continue
                F = fundamental(poses[a], poses[b])
                for k0, k1 in matches:
                    (x0, y0), (x1, y1) = keypoints[id0][k0], keypoints[id1][k1]
                    errors.append(sampson(F, x0, y0, x1, y1))
            print(summary(f"COLMAP {table}", errors))
        db.close()


if __name__ == "__main__":
    main()
