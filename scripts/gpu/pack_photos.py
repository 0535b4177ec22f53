#!/usr/bin/env python3
"""Writes a photo pack (.etop) from the JPEG folder scripts/gpu/prepare.sh made.

Runs on the GPU machine (Python 3 with Pillow and NumPy; no OpenCV needed). The folder holds
train/*.jpg and validation/*.jpg; the pack is the format documented in
src/eto/data/homography_pairs.h: b"ETOPHOTO", uint32 version 1, uint64 header length, the JSON
header {"photos": [{"split", "channels", "height", "width", "offset", "name"}]}, then each
photo's pixels as channels x height x width uint8 (planar RGB or gray), little-endian.

    python3 scripts/gpu/pack_photos.py .gpu/photos .gpu/photos.etop [--channels 3]
"""
import argparse
import json
import os
import struct
import sys

import numpy as np
from PIL import Image


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("out")
    ap.add_argument("--channels", type=int, default=3, choices=(1, 3))
    a = ap.parse_args()
    entries, chunks, offset = [], [], 0
    for split in ("train", "validation"):
        d = os.path.join(a.folder, split)
        if not os.path.isdir(d):
            sys.exit(f"pack_photos: {d} is missing")
        for name in sorted(os.listdir(d)):
            img = Image.open(os.path.join(d, name)).convert("RGB" if a.channels == 3 else "L")
            px = np.asarray(img, dtype=np.uint8)
            px = px[None] if px.ndim == 2 else px.transpose(2, 0, 1)  # planar C x H x W
            px = np.ascontiguousarray(px)
            entries.append({"split": split, "channels": int(px.shape[0]),
                            "height": int(px.shape[1]), "width": int(px.shape[2]),
                            "offset": offset, "name": f"{split}/{name}"})
            chunks.append(px.tobytes())
            offset += px.size
    header = json.dumps({"photos": entries}).encode()
    tmp = a.out + ".tmp"
    with open(tmp, "wb") as f:
        f.write(b"ETOPHOTO" + struct.pack("<IQ", 1, len(header)) + header)
        for c in chunks:
            f.write(c)
    os.replace(tmp, a.out)
    n_val = sum(e["split"] == "validation" for e in entries)
    print(f"pack_photos: {len(entries) - n_val} training and {n_val} validation photos, "
          f"{offset / 1e6:.0f} MB of pixels -> {a.out}")


if __name__ == "__main__":
    main()
