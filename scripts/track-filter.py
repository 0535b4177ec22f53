#!/usr/bin/env python3
"""The tracks a COLMAP database's verified matches form, and a copy with some of them left out.

A track is a connected component of (image, keypoint) nodes joined by the verified matches
(two_view_geometries): what the mapper can triangulate as one 3D point. A track that holds
two keypoints of one image is inconsistent: merged keypoints or a wrong match have joined
different points. Prints the tracks by the number of images they span (10: 10 or more), how
many of them are inconsistent and their share of the nodes. With --out, writes a copy of the
database whose verified matches keep only the tracks that span at least --min-images images
and, with --drop-inconsistent, hold no image twice; --split-inconsistent instead leaves out
only the matches of the keypoints of an image that a track holds twice, so that the rest of
the track stays (the raw matches table is left as it is; the mapper reads
two_view_geometries).

  scripts/track-filter.py DB [--out OUT.db --min-images N] [--drop-inconsistent | --split-inconsistent]
"""
import argparse
import collections
import shutil
import sqlite3
import struct
import sys

from colmap_tables import pair_rows


class Tracks:
    """Union-find over (image, keypoint) nodes."""

    def __init__(self, pairs):
        self.parent = {}
        for _, i1, i2, matches in pairs:
            for a, b in matches:
                ra, rb = self.root((i1, a)), self.root((i2, b))
                if ra != rb:
                    self.parent[ra] = rb
        self.nodes = collections.defaultdict(list)  # root -> its (image, keypoint) nodes
        for node in list(self.parent):
            self.nodes[self.root(node)].append(node)

    def root(self, node):
        parent = self.parent
        while parent.setdefault(node, node) != node:
            parent[node] = parent[parent[node]]
            node = parent[node]
        return node


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("db", help="COLMAP database with two_view_geometries")
    p.add_argument("--out", help="write a copy keeping the tracks that pass the filters")
    p.add_argument("--min-images", type=int, default=2, help="tracks spanning fewer are left out")
    p.add_argument("--drop-inconsistent", action="store_true",
                   help="leave out the tracks that hold two keypoints of one image")
    p.add_argument("--split-inconsistent", action="store_true",
                   help="leave out only the matches of the keypoints of an image a track holds twice")
    a = p.parse_args()
    if a.drop_inconsistent and a.split_inconsistent:
        sys.exit("--drop-inconsistent and --split-inconsistent exclude each other")
    if a.min_images < 2:
        sys.exit("--min-images must be at least 2")
    db = sqlite3.connect(a.db)
    pairs = pair_rows(db)
    tracks = Tracks(pairs)

    spans, inconsistent = collections.Counter(), collections.Counter()
    nodes = nodes_inconsistent = 0
    for members in tracks.nodes.values():
        images = [image for image, _ in members]
        span = len(set(images))
        spans[min(span, 10)] += 1
        nodes += len(images)
        if span != len(images):
            inconsistent[min(span, 10)] += 1
            nodes_inconsistent += len(images)
    print(f"{len(tracks.nodes)} tracks, {nodes} nodes, {len(pairs)} verified pairs")
    print("images spanned  tracks  inconsistent")
    for span in sorted(spans):
        label = f"{span}+" if span == 10 else f"{span}"
        print(f"{label:>14}  {spans[span]:6d}  {inconsistent[span]:12d}")
    share = 100.0 * nodes_inconsistent / max(nodes, 1)
    print(f"inconsistent tracks hold {nodes_inconsistent} of the {nodes} nodes ({share:.1f} %)")
    if not a.out:
        return

    # The tracks that pass the filters, and (--split-inconsistent) the nodes of an image that
    # its track holds twice or more.
    kept_tracks, conflicts = set(), set()
    for root, members in tracks.nodes.items():
        count = collections.Counter(image for image, _ in members)
        if len(count) < a.min_images or (a.drop_inconsistent and len(count) != len(members)):
            continue
        kept_tracks.add(root)
        if a.split_inconsistent:
            conflicts.update(node for node in members if count[node[0]] > 1)

    db.close()
    shutil.copyfile(a.db, a.out)
    out = sqlite3.connect(a.out)
    kept = total = 0
    for pair_id, i1, i2, matches in pairs:
        left = [(k1, k2) for k1, k2 in matches
                if tracks.root((i1, k1)) in kept_tracks and (i1, k1) not in conflicts
                and (i2, k2) not in conflicts]
        total += len(matches)
        kept += len(left)
        blob = struct.pack(f"<{2 * len(left)}I", *[k for m in left for k in m])
        out.execute("UPDATE two_view_geometries SET rows = ?, data = ? WHERE pair_id = ?",
                    (len(left), blob, pair_id))
    out.commit()
    print(f"{a.out}: kept {kept} of {total} verified matches")


if __name__ == "__main__":
    main()
