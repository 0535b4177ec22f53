"""eto: fast two-view local feature matching (ETO, NeurIPS 2024) from Python.

    import eto
    matcher = eto.Matcher()                        # the shipped model, default preset
    r = matcher.match("a.jpg", "b.jpg")            # paths or numpy images
    r.keypoints0, r.keypoints1, r.confidence       # N x 2, N x 2, N (float32)

The same matches as `eto match` (the C++ library underneath). Coordinates are original
pixels with integer coordinates at pixel centres (the top-left pixel covers [-0.5, 0.5]^2).
Errors: ValueError for bad input (the C++ message), RuntimeError for internal errors.
"""
from dataclasses import dataclass
import os

# OpenMP threads that spin while waiting for work take the cores another thread's match
# needs: two Python threads matching at once would run slower than one after the other. The
# policy is read when the OpenMP runtime loads (with numpy's BLAS or with libtorch): import
# eto before numpy to have it, or set OMP_WAIT_POLICY yourself.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np

from . import _eto

__version__ = _eto.__version__
__all__ = ["Matcher", "MatchResult", "load_image", "methods", "presets", "settings",
           "default_model_path", "match_pairs", "read_database", "__version__"]

_STAGES = ("view_search", "align", "rewarp")


def _setting_key(name):
    """A keyword as a setting key: `align_radius` -> `align.radius` (dotted keys pass as is)."""
    keys = {k for k, _ in _eto.setting_keys()}
    if name in keys:
        return name
    for stage in _STAGES:
        if name.startswith(stage + "_"):
            dotted = stage + "." + name[len(stage) + 1:]
            if dotted in keys:
                return dotted
    return name  # the C++ side names the unknown key and lists the known ones


def _setting_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple, np.ndarray)):
        return ",".join(str(v) for v in value)
    if value is None:
        return "model"
    return str(value)


@dataclass
class MatchResult:
    """Correspondences between two images: keypoints0[i] <-> keypoints1[i]."""
    keypoints0: np.ndarray   # N x 2 float32, pixels of image 0 (x right, y down)
    keypoints1: np.ndarray   # N x 2 float32, pixels of image 1
    confidence: np.ndarray   # N float32 in [0, 1]
    size0: tuple             # (width, height) of image 0
    size1: tuple
    match_ms: float          # time of the C++ call

    def __len__(self):
        return len(self.confidence)

    def to_dict(self):
        """The fields as a dict (arrays as numpy arrays)."""
        return {"keypoints0": self.keypoints0, "keypoints1": self.keypoints1,
                "confidence": self.confidence, "size0": self.size0, "size1": self.size1,
                "match_ms": self.match_ms}


class Matcher:
    """A matcher: the ETO network (the shipped model by default) or OpenCV's SIFT, ORB, AKAZE.

    Args:
        method: "eto", "sift", "orb" or "akaze" (`eto.methods()`).
        preset: "fast", "default", "accurate" or "pose" (`eto.presets()`); None is "default".
        model: weights file for "eto"; None: the shipped model (`eto.default_model_path()`).
        device: "cpu", "cuda" or "cuda:N".
        threads: CPU threads for the whole process (capped at the cores); None leaves them.
        fixed_threads: True keeps `threads`' count while other processes keep cores busy
            (the same arithmetic in every run: the network's float rounding depends on the
            count), False uses fewer then (the default policy, re-decided before each pair),
            None leaves the process's policy; as the CLI's `--fixed-threads`.
        **options: any setting of `eto match --help-all`, by its key (`fine_threshold=0.1`,
            `rewarp="off"`, `view_search_scales=[1, 0.5]` or `**{"view_search.scales": ...}`);
            None restores a model setting to the file's own value.

    Raises:
        ValueError: an unknown method, preset or setting, or a value it does not take.
    """

    def __init__(self, method="eto", preset=None, model=None, device="cpu", threads=None,
                 fixed_threads=None, **options):
        if fixed_threads is not None:
            _eto.set_thread_adaptation(not fixed_threads)
        if threads is not None:
            _eto.set_threads(int(threads))
        assignments = [f"{_setting_key(k)}={_setting_value(v)}" for k, v in options.items()]
        if model is None and method == "eto":
            model = default_model_path()
        self._m = _eto.Matcher(method, preset or "default", os.fspath(model) if model else "",
                               device, assignments)

    @property
    def method(self):
        return self._m.name

    def settings(self):
        """Every setting in effect, by key, as `--help-all` prints them."""
        return dict(self._m.settings())

    def match(self, image0, image1):
        """Matches two images: paths, H x W arrays (uint8, or float32 in [0, 1]) or
        H x W x 3 RGB uint8 arrays. Returns a MatchResult; the GIL is released meanwhile."""
        r = self._m.match(image0, image1)
        return MatchResult(r["keypoints0"], r["keypoints1"], r["confidence"],
                           tuple(r["size0"]), tuple(r["size1"]), r["match_ms"])

    __call__ = match

    def __repr__(self):
        return f"eto.Matcher(method={self.method!r})"


def load_image(path):
    """An image file as a numpy array: H x W (gray) or H x W x 3 (RGB), uint8, EXIF-rotated."""
    return _eto.load_image(os.fspath(path))


def methods():
    """The matching methods, e.g. ['eto', 'sift', 'orb', 'akaze']."""
    return list(_eto.methods())


def presets():
    """{name: what it runs} for the pipeline presets."""
    return dict(_eto.presets())


def settings():
    """{key: help} for every setting a Matcher takes."""
    return dict(_eto.setting_keys())


def default_model_path():
    """The weights file the "eto" method uses without `model=`: the installed one beside this
    package (<prefix>/share/eto/, for <prefix>/lib/python3.X/site-packages/eto), else the one
    the library was built with."""
    prefix = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "..")
    installed = os.path.join(prefix, "share", "eto", _eto.shipped_model_name())
    if os.path.isfile(installed):
        return os.path.normpath(installed)
    return _eto.default_model_path()


def match_pairs(images_dir, pairs, out_db, matcher=None, force=False, colmap=True,
                progress=False, max_keypoints=-1, tracks="merged", workers=0):
    """Matches many pairs of a folder into a database that is also a COLMAP database, as
    `eto match-pairs` does (resumable; per-image work cached).

    Args:
        images_dir: the folder of images.
        pairs: "exhaustive", an int k (each image with its k successors), a pairs file
            (two names a line), or a list of (name0, name1).
        out_db: the database to create or resume.
        matcher: an eto.Matcher (default: the fast preset with match-pairs' own settings,
            align.min_zncc=0.6 and align.keep_unaligned=false, as `eto match-pairs`); its
            view search does not apply here.
        force: write into an existing database eto did not make.
        colmap: write COLMAP's tables (keypoints, matches, two-view geometries) at the end,
            as `eto match-pairs` writes them (inconsistent tracks split; for eto, at most
            128 verified matches a pair).
        max_keypoints: at most this many COLMAP keypoints per image, spread over it and
            ranked by their matches' confidence, as `--max-keypoints` (-1: the method's own,
            2000 for eto and all for keypoint methods; 0: all).
        tracks: "merged" (an image's points within 2 px share one keypoint) or "anchored"
            (for one-pass eto matches: image 0's grid points are the keypoints tracks run
            through; a match joins one within 1 px), as `--tracks` (docs/MATCH_PAIRS.md).
        workers: pairs matched at once, each on an equal share of eto's threads, as
            `--workers` (0: match-pairs' own default); the database is the same whatever
            order the pairs finish in.
    Returns:
        {"requested", "matched", "skipped", "matches", "seconds"}, and with colmap a
        "colmap" dict of what the tables hold: "images", "keypoints", "pairs",
        "verified_pairs", "verified_matches", "tracks", "inconsistent_tracks" (before the
        split), "split_matches" (left out by it), "max_pair_matches" (the budget applied, 0:
        none) and "capped_matches" (left out by it).
    """
    matcher = matcher or Matcher(preset="fast",
                                 **dict(s.split("=", 1) for s in _eto.batch_settings()))
    if not isinstance(pairs, (str, int)) and not isinstance(pairs, os.PathLike):
        pairs = [(str(a), str(b)) for a, b in pairs]
    elif isinstance(pairs, os.PathLike):
        pairs = os.fspath(pairs)
    return dict(_eto.match_pairs(matcher._m, os.fspath(images_dir), pairs, os.fspath(out_db),
                                 force, colmap, progress, int(max_keypoints), str(tracks),
                                 int(workers)))


def read_database(path):
    """The pairs of a match database: a list of (name0, name1, MatchResult-like dict)."""
    out = []
    for name0, name1, k0, k1, conf in _eto.read_database(os.fspath(path)):
        out.append((name0, name1, {"keypoints0": k0, "keypoints1": k1, "confidence": conf}))
    return out
