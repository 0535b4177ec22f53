#!/usr/bin/env python3
"""The time a Python call adds to the C++ matching: wall time of Matcher.match on numpy
images minus the C++ call's own time (MatchResult.match_ms), as a share of the latter.

    PYTHONPATH=build/python python3 scripts/python-overhead.py [--preset P] [--method M] [--runs N]
"""
import argparse
import statistics
import time

import eto

p = argparse.ArgumentParser()
p.add_argument("--preset", default="default")
p.add_argument("--method", default="eto")
p.add_argument("--runs", type=int, default=10)
p.add_argument("--threads", type=int, default=2)
a = p.parse_args()
data = "/usr/share/doc/opencv-doc/examples/data"
image0, image1 = eto.load_image(f"{data}/graf1.png"), eto.load_image(f"{data}/graf3.png")
m = eto.Matcher(method=a.method, preset=a.preset, threads=a.threads)
m.match(image0, image1)
cpp, wall = [], []
for _ in range(a.runs):
    t0 = time.perf_counter()
    r = m.match(image0, image1)
    wall.append(1000 * (time.perf_counter() - t0))
    cpp.append(r.match_ms)
over = [w - c for w, c in zip(wall, cpp)]
print(f"{a.method} preset {a.preset}, graf1/graf3 800x640 RGB arrays, {a.threads} threads, "
      f"{a.runs} runs: C++ match median {statistics.median(cpp):.1f} ms, Python call median "
      f"{statistics.median(wall):.1f} ms, overhead median {statistics.median(over):.2f} ms "
      f"({100 * statistics.median(over) / statistics.median(cpp):.2f} %)")

# Two threads, two matchers, one thread each: the wall time of one match in each thread at
# once against one match alone (after a round of both, so that both are warm).
import threading
pair = [eto.Matcher(method=a.method, preset=a.preset, threads=1) for _ in range(2)]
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
for _ in range(max(3, a.runs // 2)):
    t0 = time.perf_counter()
    pair[0].match(image0, image1)
    alone.append(time.perf_counter() - t0)
    together.append(both())
print(f"one match alone (1 thread) median {1000 * statistics.median(alone):.0f} ms; one match in "
      f"each of two Python threads at once {1000 * statistics.median(together):.0f} ms "
      f"({statistics.median(together) / statistics.median(alone):.2f}x)")
