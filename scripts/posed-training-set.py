#!/usr/bin/env python3
"""The real posed training scenes as one training set of the "colmap" layout
(eto/data/depth_pairs.h): sparse ground truth per scene by scripts/posed-gt.py, the scene's
images linked beside it, and one pair list of every two images that share enough triangulated
points.

  scripts/posed-training-set.py POSED_DIR OUT_DIR [--scenes a,b,...] [--min-shared 100]
      [--max-pairs 400] [--pixel-centre 0] [--neighbours 20] [--threads 2]

POSED_DIR holds the scenes (../shared/data/posed: SCENE/sparse with cameras and poses,
SCENE/images). OUT_DIR gets OUT/SCENE/{sparse,images,work} and OUT/pairs.txt
(`SCENE NAME0 NAME1` per line). A scene whose OUT/SCENE/sparse exists is not triangulated
again. --max-pairs keeps at most that many pairs of a scene, evenly spread over its list in
image order, so that scenes of a hundred images do not drown the small ones. The default
scenes are the suggested training split (never the held-apart fountain-P11, dtu_scan65,
juice_box). Cache OUT beside the runs; it is never committed.
"""
import argparse
import os
import shutil
import subprocess
import sys

TRAINING = ("Herz-Jesu-P8,Herz-Jesu-P25,entry-P10,statue_of_liberty,mold_gold_cape,"
            "ethiopian_head,ngp_fox,gs_stitch,beer_can")
HELD_APART = {"fountain-P11", "dtu_scan65", "juice_box"}


def records(path):
    """The lines of a COLMAP text file that are not comments, split (empty ones kept: an image
    without points has an empty second line)."""
    with open(path) as f:
        return [line.split() for line in f if not line.startswith("#")]


def shared_points(sparse):
    """{(name0, name1): points both images see}, names in sorted order."""
    rows = records(os.path.join(sparse, "images.txt"))
    names = {int(r[0]): r[9] for r in rows[0::2] if r}
    shared = {}
    for r in records(os.path.join(sparse, "points3D.txt")):
        if not r:
            continue
        seen = sorted({names[int(i)] for i in r[8::2]})
        for a in range(len(seen)):
            for b in range(a + 1, len(seen)):
                key = (seen[a], seen[b])
                shared[key] = shared.get(key, 0) + 1
    return shared


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("posed")
    ap.add_argument("out")
    ap.add_argument("--scenes", default=TRAINING)
    ap.add_argument("--min-shared", type=int, default=100)
    ap.add_argument("--max-pairs", type=int, default=400)
    ap.add_argument("--pixel-centre", default="0")
    ap.add_argument("--neighbours", default="20",
                    help="posed-gt.py --neighbours: cameras each image is matched with")
    ap.add_argument("--threads", default="2")
    a = ap.parse_args()
    scenes = a.scenes.split(",")
    held = HELD_APART.intersection(scenes)
    if held:
        sys.exit(f"posed-training-set: {', '.join(sorted(held))} is held apart for validation")
    here = os.path.dirname(os.path.abspath(__file__))
    lines = []
    for s in scenes:
        src = os.path.join(os.path.abspath(a.posed), s)
        dst = os.path.join(a.out, s)
        sparse = os.path.join(dst, "sparse")
        if not os.path.isfile(os.path.join(sparse, "points3D.txt")):
            work = os.path.join(dst, "work")
            subprocess.run([sys.executable, os.path.join(here, "posed-gt.py"), src, work,
                            "--pixel-centre", a.pixel_centre, "--neighbours", a.neighbours,
                            "--threads", a.threads],
                           check=True)
            if os.path.isdir(sparse):
                shutil.rmtree(sparse)
            shutil.copytree(os.path.join(work, "sparse"), sparse)
        images = os.path.join(dst, "images")
        if not os.path.lexists(images):
            os.symlink(os.path.join(src, "images"), images)
        pairs = sorted(p for p, n in shared_points(sparse).items() if n >= a.min_shared)
        if len(pairs) > a.max_pairs:
            pairs = [pairs[i * len(pairs) // a.max_pairs] for i in range(a.max_pairs)]
        lines += [f"{s} {p[0]} {p[1]}\n" for p in pairs]
        print(f"{s}: {len(pairs)} pairs", flush=True)
    with open(os.path.join(a.out, "pairs.txt"), "w") as f:
        f.write("# scene image0 image1: pairs sharing >= %d triangulated points\n" % a.min_shared)
        f.writelines(lines)
    print(f"{len(lines)} pairs of {len(scenes)} scenes in {os.path.join(a.out, 'pairs.txt')}")


if __name__ == "__main__":
    sys.exit(main())
