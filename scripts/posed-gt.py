#!/usr/bin/env python3
"""Sparse ground truth for a scene of known cameras and poses: 3D points triangulated by COLMAP
with the poses held fixed, kept when seen in >= 3 images with a low reprojection error.

A scene folder holds a COLMAP model `sparse/` (cameras and world-to-camera poses; its points
are ignored) and its images in `images/` (or in the folder itself, as `eto render-rooms`
writes rooms). The chain: `colmap feature_extractor` (SIFT) -> the known model rewritten with
the database's image ids (COLMAP numbers images in its own order) -> `exhaustive_matcher` (or,
with --neighbours K, `matches_importer` on each image's K nearest cameras by viewing direction,
which the known poses give) ->
`point_triangulator` (poses and intrinsics fixed) -> the points filtered -> OUT/sparse, a COLMAP
text model whose points give each image sparse depth (eto/data/colmap_model.h reads it).

  scripts/posed-gt.py SCENE OUT [--pixel-centre 0.5] [--min-track 3] [--max-error 1]
                      [--neighbours K] [--threads 2] [--colmap colmap]

--pixel-centre: where the scene's model puts the top-left pixel's centre (COLMAP: 0.5; the
posed scenes of ../shared/data/posed store OpenCV's 0). OUT is a work folder (database,
COLMAP's output); rerunning with the same OUT starts over.
"""
import argparse
import os
import shutil
import sqlite3
import subprocess
import sys

# Camera models whose parameters start f, cx, cy (else fx, fy, cx, cy).
ONE_FOCAL = {"SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL", "SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE"}


def records(path):
    with open(path) as f:
        return [line.rstrip("\n") for line in f if not line.startswith("#")]


def run(cmd, log):
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    with open(log, "w") as f:
        r = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
    if r.returncode != 0:
        sys.exit(f"posed-gt: {' '.join(cmd[:2])} failed ({r.returncode}); see {log}")


def rotation(qw, qx, qy, qz):
    return [[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
            [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
            [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)]]


def neighbour_pairs(headers, k):
    """Each image with the k others whose viewing directions are nearest (then the nearest
    centres): the pairs worth matching when the poses are known. headers: images.txt rows."""
    views = []
    for h in headers:
        q = [float(v) for v in h[1:5]]
        t = [float(v) for v in h[5:8]]
        R = rotation(*q)
        centre = [-sum(R[r][c] * t[r] for r in range(3)) for c in range(3)]
        views.append((h[9], [R[2][c] for c in range(3)], centre))  # R^T (0, 0, 1)
    pairs = set()
    for i, (name, d, c) in enumerate(views):
        def key(j):
            dot = sum(a * b for a, b in zip(d, views[j][1]))
            return (-round(dot, 6), sum((a - b) ** 2 for a, b in zip(c, views[j][2])))
        for j in sorted((j for j in range(len(views)) if j != i), key=key)[:k]:
            pairs.add(tuple(sorted((name, views[j][0]))))
    return sorted(pairs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--pixel-centre", type=float, default=0.5)
    ap.add_argument("--min-track", type=int, default=3)
    ap.add_argument("--max-error", type=float, default=1.0)
    ap.add_argument("--neighbours", type=int, default=0,
                    help="match each image with this many nearest cameras only (0: every pair)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--colmap", default="colmap")
    a = ap.parse_args()
    scene = os.path.abspath(a.scene)
    images = os.path.join(scene, "images") if os.path.isdir(os.path.join(scene, "images")) else scene
    model = os.path.join(scene, "sparse")
    for f in ("cameras.txt", "images.txt"):
        if not os.path.isfile(os.path.join(model, f)):
            sys.exit(f"posed-gt: {model}/{f} not found (a text model of the known cameras and poses)")
    if os.path.exists(a.out):
        shutil.rmtree(a.out)
    known, tri, final = (os.path.join(a.out, d) for d in ("known", "triangulated", "sparse"))
    for d in (known, tri, final):
        os.makedirs(d)

    # The known images, as the model names them (relative to the image folder).
    lines = records(os.path.join(model, "images.txt"))
    headers = [lines[k].split() for k in range(0, len(lines), 2) if lines[k].strip()]
    names = [h[9] for h in headers]
    with open(os.path.join(a.out, "images.list"), "w") as f:
        f.write("".join(n + "\n" for n in names))
    db = os.path.join(a.out, "database.db")
    t = str(a.threads)
    run([a.colmap, "feature_extractor", "--database_path", db, "--image_path", images,
         "--image_list_path", os.path.join(a.out, "images.list"), "--ImageReader.camera_model",
         "PINHOLE", "--SiftExtraction.use_gpu", "0", "--SiftExtraction.num_threads", t],
        os.path.join(a.out, "feature_extractor.log"))

    # The known model with the database's image and camera ids, in COLMAP's pixel convention.
    con = sqlite3.connect(db)
    db_ids = {name: (image_id, camera_id) for image_id, name, camera_id in
              con.execute("SELECT image_id, name, camera_id FROM images")}
    con.close()
    cameras = {}
    for line in records(os.path.join(model, "cameras.txt")):
        tok = line.split()
        if not tok:
            continue
        params = [float(v) for v in tok[4:]]
        c = 1 if tok[1] in ONE_FOCAL else 2
        params[c] += 0.5 - a.pixel_centre
        params[c + 1] += 0.5 - a.pixel_centre
        cameras[tok[0]] = (tok[1], tok[2], tok[3], params)
    out_cameras, out_images = [], []
    for h in headers:
        if h[9] not in db_ids:
            sys.exit(f"posed-gt: COLMAP did not read image {h[9]}")
        image_id, camera_id = db_ids[h[9]]
        m, w, hgt, params = cameras[h[8]]
        out_cameras.append(f"{camera_id} {m} {w} {hgt} " + " ".join(f"{p:.17g}" for p in params))
        out_images.append(" ".join([str(image_id)] + h[1:8] + [str(camera_id), h[9]]) + "\n")
    with open(os.path.join(known, "cameras.txt"), "w") as f:
        f.write("\n".join(sorted(set(out_cameras))) + "\n")
    with open(os.path.join(known, "images.txt"), "w") as f:
        f.write("".join(line + "\n" for line in out_images))
    open(os.path.join(known, "points3D.txt"), "w").close()

    if a.neighbours > 0 and a.neighbours < len(headers) - 1:
        match_list = os.path.join(a.out, "match-list.txt")
        with open(match_list, "w") as f:
            f.write("".join(f"{x} {y}\n" for x, y in neighbour_pairs(headers, a.neighbours)))
        run([a.colmap, "matches_importer", "--database_path", db, "--match_list_path", match_list,
             "--match_type", "pairs", "--SiftMatching.use_gpu", "0", "--SiftMatching.num_threads",
             t], os.path.join(a.out, "matches_importer.log"))
    else:
        run([a.colmap, "exhaustive_matcher", "--database_path", db, "--SiftMatching.use_gpu",
             "0", "--SiftMatching.num_threads", t], os.path.join(a.out, "exhaustive_matcher.log"))
    run([a.colmap, "point_triangulator", "--database_path", db, "--image_path", images,
         "--input_path", known, "--output_path", tri], os.path.join(a.out, "point_triangulator.log"))
    run([a.colmap, "model_converter", "--input_path", tri, "--output_path", tri, "--output_type",
         "TXT"], os.path.join(a.out, "model_converter.log"))

    # Keep the points seen in enough images with a low error; the others' observations go.
    kept, total = {}, 0
    for line in records(os.path.join(tri, "points3D.txt")):
        tok = line.split()
        if not tok:
            continue
        total += 1
        if (len(tok) - 8) // 2 >= a.min_track and float(tok[7]) <= a.max_error:
            kept[tok[0]] = line
    with open(os.path.join(final, "points3D.txt"), "w") as f:
        f.write("# POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n")
        f.write("".join(kept[k] + "\n" for k in kept))
    lines = records(os.path.join(tri, "images.txt"))
    with open(os.path.join(final, "images.txt"), "w") as f:
        for k in range(0, len(lines) - 1, 2):
            p = lines[k + 1].split()
            for i in range(2, len(p), 3):
                if p[i] not in kept:
                    p[i] = "-1"
            f.write(lines[k] + "\n" + " ".join(p) + "\n")
    shutil.copy(os.path.join(tri, "cameras.txt"), os.path.join(final, "cameras.txt"))
    print(f"{len(headers)} images, {total} points triangulated, {len(kept)} kept (track >= "
          f"{a.min_track}, error <= {a.max_error} px): {final}")


if __name__ == "__main__":
    main()
