"""Match two images with eto and save a picture of the matches.

    PYTHONPATH=build/python python3 examples/python/match.py A.jpg B.jpg [matches.png]
"""
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

import eto
import eto.viz

image0, image1 = sys.argv[1], sys.argv[2]
out = sys.argv[3] if len(sys.argv) > 3 else "matches.png"
matcher = eto.Matcher(preset="default")
result = matcher.match(image0, image1)
print(f"{len(result)} matches in {result.match_ms:.0f} ms")
eto.viz.plot_matches(image0, image1, result)
plt.savefig(out, dpi=100, bbox_inches="tight")
print(f"picture in {out}")
