"""The Python package against the C++ program: same matches, numpy in and out, errors as
exceptions, the GIL released, batch matching and hloc's layout. Run by `ctest -R Python`
(PYTHONPATH=build/python, ETO_CLI=build/eto)."""
import eto  # first: before numpy loads the OpenMP runtime (eto/__init__.py)
import eto.hloc
import eto.viz

import json
import os
import random
import statistics
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

DATA = "/usr/share/doc/opencv-doc/examples/data"
GRAF1, GRAF3 = f"{DATA}/graf1.png", f"{DATA}/graf3.png"
CLI = os.environ.get("ETO_CLI", "build/eto")


def test_the_api_a_user_sees():
    assert eto.__version__.count(".") == 2
    assert eto.methods() == ["eto", "sift", "orb", "akaze"]
    assert set(eto.presets()) == {"fast", "default", "accurate", "pose"}
    assert "fine_threshold" in eto.settings() and "align.radius" in eto.settings()
    assert os.path.isfile(eto.default_model_path())
    m = eto.Matcher(method="sift", fine_threshold=0.2, align_radius=8,
                    view_search_scales=[1, 0.5], rewarp="off")
    s = m.settings()
    assert s["fine_threshold"] == "0.2" and s["align.radius"] == "8"
    assert s["view_search.scales"] == "1,0.5" and s["rewarp"] == "off"
    assert eto.Matcher(preset="pose").settings()["fine_threshold"] == "0.1"


@pytest.mark.parametrize("method", ["eto", "sift"])
def test_same_matches_as_the_cli_to_the_last_digit(tmp_path, method):
    out = tmp_path / "m.json"
    # The same threads, the same arithmetic: held, whatever else keeps the cores busy.
    threads = str(min(2, len(os.sched_getaffinity(0))))
    subprocess.run([CLI, "--threads", threads, "--fixed-threads", "match", GRAF1, GRAF3,
                    "--method", method, "--out", str(out)], check=True, capture_output=True)
    cli = json.loads(out.read_text())
    try:
        r = eto.Matcher(method=method, threads=int(threads), fixed_threads=True).match(GRAF1, GRAF3)
    finally:
        eto._eto.set_thread_adaptation(True)  # the default policy for the later tests
    want = np.array(cli["matches"], np.float64).reshape(-1, 5)
    assert len(r) == cli["num_matches"] == len(want) > 100
    got = np.concatenate([r.keypoints0, r.keypoints1, r.confidence[:, None]], 1)
    assert np.array_equal(got.astype(np.float64), want), "matches differ from `eto match`"
    assert r.size0 == tuple(cli["size0"]) and r.size1 == tuple(cli["size1"])
    assert r.keypoints0.dtype == np.float32 and r.keypoints0.shape == (len(r), 2)
    assert set(r.to_dict()) == {"keypoints0", "keypoints1", "confidence", "size0", "size1",
                                "match_ms"}


def test_numpy_images_match_as_their_files_do():
    sift = eto.Matcher(method="sift")
    from_files = sift.match(GRAF1, GRAF3)
    rgb0, rgb1 = eto.load_image(GRAF1), eto.load_image(GRAF3)
    assert rgb0.dtype == np.uint8 and rgb0.ndim == 3 and rgb0.shape[2] == 3
    from_rgb = sift.match(rgb0, rgb1)
    assert np.array_equal(from_files.keypoints0, from_rgb.keypoints0)
    assert np.array_equal(from_files.keypoints1, from_rgb.keypoints1)
    gray0 = rgb0.mean(axis=2).astype(np.uint8)
    gray1 = rgb1.mean(axis=2).astype(np.uint8)
    assert len(sift.match(gray0, gray1)) > 100
    assert len(sift.match(gray0.astype(np.float32) / 255, gray1.astype(np.float32) / 255)) > 100
    # Strided views are accepted (copied), not misread.
    assert len(sift.match(rgb0[::2, ::2], rgb1[::2, ::2])) > 20


def test_bad_input_raises_value_error_with_the_cpp_message(tmp_path):
    with pytest.raises(ValueError, match="unknown preset 'quick'"):
        eto.Matcher(preset="quick")
    with pytest.raises(ValueError, match="unknown setting 'fine_treshold'"):
        eto.Matcher(fine_treshold=0.1)
    with pytest.raises(ValueError, match="confidence thresholds must lie in"):
        eto.Matcher(fine_threshold=2)
    with pytest.raises(ValueError, match="unknown matching method"):
        eto.Matcher(method="superglue")
    m = eto.Matcher(method="orb")
    with pytest.raises(ValueError, match="does not exist"):
        m.match(str(tmp_path / "none.png"), GRAF3)
    with pytest.raises(ValueError, match="H x W"):
        m.match(np.zeros((4, 4, 5), np.uint8), GRAF3)
    with pytest.raises(ValueError, match="uint8 or float32"):
        m.match(np.zeros((64, 64), np.int64), GRAF3)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        m.match(np.full((64, 64), 3.0, np.float32), GRAF3)
    with pytest.raises(ValueError, match="path or a numpy array"):
        m.match(42, GRAF3)


def _mutations(data, rng, count):
    """Byte-level mutations: overwritten header bytes, truncations, insertions, deletions."""
    for _ in range(count):
        b = bytearray(data)
        kind = rng.randrange(4)
        if kind == 0:
            for _ in range(rng.randrange(1, 8)):
                b[rng.randrange(min(len(b), 256))] = rng.randrange(256)
        elif kind == 1:
            b = b[:rng.randrange(1, len(b))]
        elif kind == 2:
            i = rng.randrange(len(b))
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
        else:
            i = rng.randrange(len(b))
            del b[i:i + rng.randrange(1, 64)]
        yield bytes(b)


def test_mutated_image_files_give_images_or_value_errors(tmp_path):
    """The fuzz inputs of the C++ loader tests, through Python: never a crash."""
    seed_jpg = tmp_path / "seed.jpg"
    subprocess.run([CLI, "match", GRAF1, GRAF3, "--method", "orb", "--resize", "160",
                    "--viz", str(seed_jpg)], check=True, capture_output=True)
    seeds = {".png": open(GRAF1, "rb").read(), ".jpg": seed_jpg.read_bytes()}
    rng = random.Random(11)
    m = eto.Matcher(method="orb", resize="160")
    loaded = refused = 0
    for ext, data in seeds.items():
        for i, bytes_ in enumerate(_mutations(data, rng, 150)):
            path = tmp_path / f"m{i}{ext}"
            path.write_bytes(bytes_)
            try:
                image = eto.load_image(path)
                assert image.dtype == np.uint8
                if i % 15 == 0:
                    m.match(path, GRAF3)
                loaded += 1
            except ValueError as e:
                assert str(path) in str(e)
                refused += 1
    assert loaded > 0 and refused > 0


def test_matching_releases_the_gil_and_threads_give_the_same_matches():
    """While a match runs, other Python threads run; two threads with two matchers give the
    matches one thread gives."""
    image0, image1 = eto.load_image(GRAF1), eto.load_image(GRAF3)
    matcher = eto.Matcher(method="sift")
    done = threading.Event()
    ticks = 0

    def work():
        for _ in range(2):
            matcher.match(image0, image1)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    while not done.is_set():
        ticks += 1
    t.join()
    assert ticks > 10000, "the main thread did not run while matching: the GIL was held"

    matchers = [eto.Matcher(preset="fast") for _ in range(2)]
    want = matchers[0].match(image0, image1)
    got = [None, None]

    def one(i):
        got[i] = matchers[i].match(image0, image1)

    threads = [threading.Thread(target=one, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in got:
        assert np.array_equal(r.keypoints1, want.keypoints1)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores")
@pytest.mark.parametrize("method", ["eto", "sift"])
def test_two_threads_match_in_parallel(method):
    """Two Python threads, two matchers of one thread each: one match in each at once takes
    less than 1.6x one match alone (docs/PYTHON.md has the measured figures)."""
    image0, image1 = eto.load_image(GRAF1), eto.load_image(GRAF3)
    preset = "fast" if method == "eto" else None
    pair = [eto.Matcher(method=method, preset=preset, threads=1) for _ in range(2)]

    def both():
        ts = [threading.Thread(target=m.match, args=(image0, image1)) for m in pair]
        t0 = time.perf_counter()
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        return time.perf_counter() - t0

    both()
    alone, together = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        pair[0].match(image0, image1)
        alone.append(time.perf_counter() - t0)
        together.append(both())
    ratio = statistics.median(together) / statistics.median(alone)
    assert ratio < 1.6, f"two threads took {ratio:.2f}x one alone"


def test_match_pairs_database_and_hloc_export(tmp_path):
    h5py = pytest.importorskip("h5py")
    images = tmp_path / "images"
    images.mkdir()
    for name in ("graf1.png", "graf3.png"):
        (images / name).write_bytes(open(f"{DATA}/{name}", "rb").read())
    (images / "graf1_copy.png").write_bytes(open(GRAF1, "rb").read())
    sift = eto.Matcher(method="sift")
    summary = eto.match_pairs(images, "exhaustive", tmp_path / "db.db", matcher=sift)
    assert summary["requested"] == 3 and summary["matched"] == 3
    tables = summary["colmap"]
    assert tables["images"] == 3 and tables["pairs"] == 3
    assert 1 <= tables["verified_pairs"] <= 3 and tables["verified_matches"] > 0
    assert tables["max_pair_matches"] == 0 and tables["capped_matches"] == 0  # SIFT: all
    again = eto.match_pairs(images, "exhaustive", tmp_path / "db.db", matcher=sift)
    assert again["skipped"] == 3 and again["matched"] == 0
    eto.match_pairs(images, "exhaustive", tmp_path / "budget.db", matcher=sift, max_keypoints=100)
    import sqlite3
    con = sqlite3.connect(tmp_path / "budget.db")
    assert max(rows for (rows,) in con.execute("SELECT rows FROM keypoints")) == 100
    con.close()
    with pytest.raises(ValueError, match="max keypoints"):
        eto.match_pairs(images, "exhaustive", tmp_path / "bad.db", matcher=sift, max_keypoints=5)
    with pytest.raises(ValueError, match="tracks"):
        eto.match_pairs(images, "exhaustive", tmp_path / "bad.db", matcher=sift, tracks="chains")
    anchored = eto.match_pairs(images, "exhaustive", tmp_path / "anchored.db", matcher=sift,
                               tracks="anchored")
    assert anchored["matched"] == 3
    # Two pairs at once: the same pairs, written in list order.
    workers = eto.match_pairs(images, "exhaustive", tmp_path / "workers.db", matcher=sift,
                              workers=2, colmap=False)
    assert workers["matched"] == 3
    import sqlite3
    def pairs(path):
        with sqlite3.connect(path) as con:
            return list(con.execute("SELECT name0, name1 FROM eto_pairs ORDER BY rowid"))
    assert pairs(tmp_path / "workers.db") == pairs(tmp_path / "db.db")
    with pytest.raises(ValueError, match="workers"):
        eto.match_pairs(images, "exhaustive", tmp_path / "bad.db", matcher=sift, workers=-1)
    with pytest.raises(ValueError, match="not made by eto"):
        import sqlite3
        con = sqlite3.connect(tmp_path / "other.db")
        con.execute("CREATE TABLE t (x)")
        con.commit()
        con.close()
        eto.match_pairs(images, "exhaustive", tmp_path / "other.db", matcher=sift)
    # The default matcher is match-pairs': the fast preset with its batch settings on top.
    default = eto.match_pairs(images, [("graf1.png", "graf3.png")], tmp_path / "eto.db",
                              colmap=False)
    assert default["matched"] == 1 and "colmap" not in default
    resumed = eto.match_pairs(images, [("graf1.png", "graf3.png")], tmp_path / "eto.db")
    assert resumed["skipped"] == 1 and resumed["colmap"]["max_pair_matches"] == 128
    con = sqlite3.connect(tmp_path / "eto.db")
    (record,), = con.execute("SELECT value FROM eto_meta WHERE key = 'matcher'")
    con.close()
    assert record.startswith("method=eto") and ",zncc:0.6," in record, record
    assert ",drop_unaligned" in record, record
    pairs = eto.read_database(tmp_path / "db.db")
    assert len(pairs) == 3
    direct = sift.match(images / "graf1.png", images / "graf3.png")
    stored = dict(((a, b), r) for a, b, r in pairs)[("graf1.png", "graf3.png")]
    assert np.array_equal(stored["keypoints0"], direct.keypoints0)

    features, matches = tmp_path / "features.h5", tmp_path / "matches.h5"
    n_images, n_pairs = eto.hloc.export(pairs, features, matches)
    assert (n_images, n_pairs) == (3, 3)
    # Read back as hloc's COLMAP import does (hloc/utils/io.py: get_keypoints, get_matches).
    with h5py.File(features, "r") as f, h5py.File(matches, "r") as g:
        for name0, name1, r in pairs:
            kp0 = f[name0]["keypoints"].__array__()
            kp1 = f[name1]["keypoints"].__array__()
            group = g[eto.hloc.names_to_pair(name0, name1)]
            matches0 = group["matches0"].__array__()
            scores0 = group["matching_scores0"].__array__()
            assert matches0.shape == (len(kp0),) and scores0.shape == matches0.shape
            idx = np.where(matches0 != -1)[0]
            m = np.stack([idx, matches0[idx]], -1)
            assert len(m) > 0.5 * len(r["confidence"])
            # Each exported match is one of eto's, within the merge radius.
            pts = np.concatenate([kp0[m[:, 0]], kp1[m[:, 1]]], 1)
            ours = np.concatenate([r["keypoints0"], r["keypoints1"]], 1)
            d = np.abs(pts[:, None, :] - ours[None, :, :]).max(-1).min(1)
            assert d.max() <= 1.0 + 1e-4
            assert len(set(m[:, 1].tolist())) == len(m)  # one-to-one


def test_plot_matches_draws_a_figure(tmp_path):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    r = eto.Matcher(method="sift").match(GRAF1, GRAF3)
    ax = eto.viz.plot_matches(GRAF1, GRAF3, r, max_lines=200)
    assert len(ax.lines) == 200
    plt.savefig(tmp_path / "m.png")
    assert (tmp_path / "m.png").stat().st_size > 10000


def test_example_script_saves_a_picture(tmp_path):
    pytest.importorskip("matplotlib")
    src = os.environ.get("ETO_SOURCE_DIR", ".")
    out = tmp_path / "matches.png"
    r = subprocess.run([sys.executable, f"{src}/examples/python/match.py", GRAF1, GRAF3, str(out)],
                       capture_output=True, text=True, env=dict(os.environ, MPLBACKEND="Agg"))
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 10000
