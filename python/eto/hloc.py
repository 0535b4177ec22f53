"""Export matches to hloc's HDF5 layout, so that hloc's COLMAP import (triangulation,
reconstruction, localisation) reads eto's matches as it reads SuperPoint + LightGlue's.

Features file: one group per image name (a '/' in a name nests groups, as h5py does), with
`keypoints` (N x 2 float32, pixel centres at integer coordinates, hloc's convention).
Matches file: one group per pair, named as hloc's `names_to_pair` names it
("name0/name1" with '/' inside a name replaced by '-'), with `matches0` (int32, one entry per
keypoint of image 0: the index of its match in image 1, or -1) and `matching_scores0`.
Keypoints of an image are shared by its pairs: those within `merge_radius` pixels of each
other become one, so that tracks form, and each pair keeps its matches one-to-one on them, the
most confident first: the COLMAP export's own merging and selection (eto/batch/colmap_export.h).
"""
import numpy as np

from . import _eto


def names_to_pair(name0, name1, separator="/"):
    """hloc's pair name."""
    return separator.join((name0.replace("/", "-"), name1.replace("/", "-")))


def export(pairs, features_path, matches_path, merge_radius=1.0):
    """Writes `pairs` — an iterable of (name0, name1, result), result an eto.MatchResult or a
    dict with keypoints0 / keypoints1 / confidence (eto.read_database gives such a list) — as
    hloc's features and matches files. Returns (number of images, number of pairs)."""
    import h5py

    pairs = list(pairs)
    mergers = {}
    assigned = []
    for name0, name1, r in pairs:
        d = r if isinstance(r, dict) else r.to_dict()
        k0 = np.asarray(d["keypoints0"], np.float32)
        k1 = np.asarray(d["keypoints1"], np.float32)
        ids0 = mergers.setdefault(name0, _eto.KeypointMerger(merge_radius)).add(k0)
        ids1 = mergers.setdefault(name1, _eto.KeypointMerger(merge_radius)).add(k1)
        assigned.append((name0, name1, ids0, ids1, np.asarray(d["confidence"], np.float32)))
    keypoints = {name: m.keypoints() for name, m in mergers.items()}
    with h5py.File(features_path, "w") as f:
        for name, points in keypoints.items():
            f.create_group(name).create_dataset("keypoints", data=points)
    with h5py.File(matches_path, "w") as f:
        for name0, name1, ids0, ids1, conf in assigned:
            n0 = len(keypoints[name0])
            matches0 = np.full(n0, -1, np.int32)
            scores0 = np.zeros(n0, np.float32)
            kept = np.asarray(_eto.one_to_one(conf, ids0, ids1), np.int64)
            matches0[ids0[kept]] = ids1[kept]
            scores0[ids0[kept]] = conf[kept]
            g = f.create_group(names_to_pair(name0, name1))
            g.create_dataset("matches0", data=matches0)
            g.create_dataset("matching_scores0", data=scores0)
    return len(mergers), len(assigned)
