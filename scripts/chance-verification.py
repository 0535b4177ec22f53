#!/usr/bin/env python3
"""Does COLMAP verification in match-pairs let unrelated pairs through?

Builds, from the posed scenes (../shared/data/posed layout: SCENE/images, SCENE/pairs_with_gt.txt),
one image folder (links named SCENE__IMAGE) and one pair list: every listed pair of the chosen
scenes (related) and as many pairs of images of two different scenes (unrelated; the two
Herz-Jesu scenes show one facade and are never paired as unrelated). Matches them once with
`eto match-pairs`, then rewrites the COLMAP tables under each verification setting (a string
of match-pairs flags) and prints how many related and unrelated pairs enter
two_view_geometries.

  scripts/chance-verification.py POSED_DIR OUT_DIR [--scenes a,b,...] [--unrelated N]
      [--setting "--verify-px 4" --setting "--verify-px 1 --min-inliers 30" ...]
      [--eto build/eto] [--threads 2] [-- extra match-pairs flags]
"""
import argparse
import os
import random
import sqlite3
import subprocess
import sys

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
                    help="match-pairs verification flags (repeatable; default: its own)")
    ap.add_argument("--eto", default=os.path.join(os.path.dirname(__file__), "..", "build", "eto"))
    ap.add_argument("--threads", default="2")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("extra", nargs="*")
    a = ap.parse_args()

    scenes = a.scenes.split(",")
    images_dir = os.path.join(a.out, "images")
    os.makedirs(images_dir, exist_ok=True)
    names = {}
    related = []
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
                    related.append((f"{s}__{os.path.basename(t[0])}", f"{s}__{os.path.basename(t[1])}"))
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
    for value in a.setting or ["--verify-px 4 --min-inliers 15"]:
        cmd = [a.eto, "--threads", a.threads, "match-pairs", "--images", images_dir, "--pairs",
               pairs_file, "--out", db] + value.split() + a.extra
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        con = sqlite3.connect(db)
        ids = dict(con.execute("SELECT name, image_id FROM images"))
        verified = {r[0] for r in con.execute("SELECT pair_id FROM two_view_geometries WHERE rows > 0")}
        con.close()

        def pair_id(p):
            i, j = sorted((ids[p[0]], ids[p[1]]))
            return i * 2147483647 + j

        r = sum(pair_id(p) in verified for p in related)
        u = sum(pair_id(p) in verified for p in unrelated)
        rows.append((value, r, u))
    width = max(len(v) for v, _, _ in rows)
    print(f"{'setting':>{width}} | related verified | unrelated verified")
    for value, r, u in rows:
        print(f"{value:>{width}} | {r:4d} / {len(related)} ({100 * r / len(related):5.1f} %) | "
              f"{u:4d} / {len(unrelated)} ({100 * u / len(unrelated):5.1f} %)")


if __name__ == "__main__":
    sys.exit(main())
