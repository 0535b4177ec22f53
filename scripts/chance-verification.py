#!/usr/bin/env python3
"""Does COLMAP verification in match-pairs let unrelated pairs through?

Builds, from the posed scenes (../shared/data/posed layout: SCENE/images, SCENE/pairs_with_gt.txt),
one image folder (links named SCENE__IMAGE) and one pair list: every listed pair of the chosen
scenes (related) and as many pairs of images of two different scenes (unrelated; the two
Herz-Jesu scenes show one facade and are never paired as unrelated). Matches them once with
`eto match-pairs`, then rewrites the COLMAP tables under each verification setting (a string
of match-pairs flags) and prints how many pairs enter two_view_geometries: related pairs whose
inliers agree with the true pose (median symmetric epipolar distance under the pairs file's
K0, K1, T_0to1 at most 4 px), related pairs verified with a wrong geometry, unrelated pairs.

  scripts/chance-verification.py POSED_DIR OUT_DIR [--scenes a,b,...] [--unrelated N]
      [--setting "--min-inliers 15 --min-inlier-ratio 0" --setting "--verify-px 1" ...]
      [--eto build/eto] [--threads 2] [--match-flags "--method sift"]
"""
import argparse
import math
import os
import random
import sqlite3
import subprocess
import sys

import colmap_tables

TRAINING = ("Herz-Jesu-P8,Herz-Jesu-P25,entry-P10,statue_of_liberty,mold_gold_cape,"
            "ethiopian_head,ngp_fox,gs_stitch,beer_can")
SAME_PLACE = [{"Herz-Jesu-P8", "Herz-Jesu-P25"}]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("posed")
    ap.add_argument("out")
    ap.add_argument("--scenes", default=TRAINING)
    ap.add_argument("--unrelated", type=int, default=300)
    ap.add_argument("--setting", action="append", default=None,
                    help="match-pairs verification flags (repeatable; default: match-pairs' own)")
    ap.add_argument("--eto", default=os.path.join(os.path.dirname(__file__), "..", "build", "eto"))
    ap.add_argument("--threads", default="2")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--match-flags", default="",
                    help="more match-pairs flags, the same for every setting, e.g. '--method sift'")
    a = ap.parse_args()

    scenes = a.scenes.split(",")
    images_dir = os.path.join(a.out, "images")
    os.makedirs(images_dir, exist_ok=True)
    names = {}
    related = []
    truth = {}
    for s in scenes:
        src = os.path.join(os.path.abspath(a.posed), s, "images")
        names[s] = sorted(os.listdir(src))
        for n in names[s]:
            link = os.path.join(images_dir, f"{s}__{n}")
            if not os.path.lexists(link):
                os.symlink(os.path.join(src, n), link)
        with open(os.path.join(a.posed, s, "pairs_with_gt.txt")) as f:
            for line in f:
                t = line.split()
                if len(t) >= 2:
                    pair = (f"{s}__{os.path.basename(t[0])}", f"{s}__{os.path.basename(t[1])}")
                    related.append(pair)
                    if len(t) >= 38:
                        truth[pair] = TrueFundamental([float(v) for v in t[4:38]])
    rng = random.Random(a.seed)
    unrelated = set()
    while len(unrelated) < a.unrelated:
        s0, s1 = rng.sample(scenes, 2)
        if any({s0, s1} <= g for g in SAME_PLACE):
            continue
        unrelated.add((f"{s0}__{rng.choice(names[s0])}", f"{s1}__{rng.choice(names[s1])}"))
    unrelated = sorted(unrelated)
    pairs_file = os.path.join(a.out, "pairs.txt")
    with open(pairs_file, "w") as f:
        for p in related + unrelated:
            f.write(f"{p[0]} {p[1]}\n")

    db = os.path.join(a.out, "pairs.db")
    print(f"{len(related)} related pairs of {len(scenes)} scenes, {len(unrelated)} unrelated",
          flush=True)
    rows = []
    for value in a.setting or [""]:
        cmd = [a.eto, "--threads", a.threads, "match-pairs", "--images", images_dir, "--pairs",
               pairs_file, "--out", db] + value.split() + a.match_flags.split()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        inliers = VerifiedInliers(db)
        correct = sum(p in inliers and p in truth and MedianEpipolar(truth[p], inliers[p]) <= 4
                      for p in related)
        wrong = sum(p in inliers for p in related) - correct
        u = sum(p in inliers for p in unrelated)
        rows.append((value or "(defaults)", correct, wrong, u))
    width = max(len(v) for v, *_ in rows)
    print(f"{'setting':>{width}} | related, true geometry | related, wrong geometry | "
          f"unrelated verified")
    for value, c, w, u in rows:
        print(f"{value:>{width}} | {c:4d} / {len(related)} ({100 * c / len(related):5.1f} %) | "
              f"{w:4d} / {len(related)} ({100 * w / len(related):5.1f} %) | "
              f"{u:4d} / {len(unrelated)} ({100 * u / len(unrelated):5.1f} %)")


def MatMul(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def Inverse(m):
    (a, b, c), (d, e, f), (g, h, i) = m
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return [[(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det],
            [(f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det],
            [(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det]]


def TrueFundamental(v):
    """F = K1^-T [t]x R K0^-1 from a pairs_with_gt.txt row's K0 (9), K1 (9), T_0to1 (16)."""
    K0 = [v[0:3], v[3:6], v[6:9]]
    K1 = [v[9:12], v[12:15], v[15:18]]
    P = v[18:34]
    R = [P[0:3], P[4:7], P[8:11]]
    t = [P[3], P[7], P[11]]
    tx = [[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]
    K1inv_t = [list(r) for r in zip(*Inverse(K1))]
    return MatMul(MatMul(K1inv_t, MatMul(tx, R)), Inverse(K0))


def MedianEpipolar(F, points):
    """Median symmetric epipolar distance (px) of (x0, y0, x1, y1) under F."""
    d = []
    for x0, y0, x1, y1 in points:
        l1 = [F[r][0] * x0 + F[r][1] * y0 + F[r][2] for r in range(3)]
        l0 = [F[0][c] * x1 + F[1][c] * y1 + F[2][c] for c in range(3)]
        e = abs(l1[0] * x1 + l1[1] * y1 + l1[2])
        d.append(0.5 * (e / max(1e-12, math.hypot(l1[0], l1[1])) +
                        e / max(1e-12, math.hypot(l0[0], l0[1]))))
    d.sort()
    return d[len(d) // 2] if d else float("inf")


def VerifiedInliers(db):
    """{(name0, name1): [(x0, y0, x1, y1), ...]} of two_view_geometries, both name orders, in
    eto's pixels."""
    con = sqlite3.connect(db)
    names = dict(con.execute("SELECT image_id, name FROM images"))
    points = colmap_tables.keypoints(con)
    out = {}
    for _, i, j, matches in colmap_tables.pair_rows(con):
        m = [points[i][k0] + points[j][k1] for k0, k1 in matches]
        out[(names[i], names[j])] = m
        out[(names[j], names[i])] = [(x1, y1, x0, y0) for x0, y0, x1, y1 in m]
    con.close()
    return out


if __name__ == "__main__":
    sys.exit(main())
