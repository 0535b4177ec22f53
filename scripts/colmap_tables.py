"""The conventions of a COLMAP database that eto's scripts read (one source for them all, as
src/eto/batch/colmap_schema.h is for the C++ side): pair ids, keypoints in eto's pixels, the
keypoint-id rows of a pair table (matches or two_view_geometries)."""
import struct
import sys

PAIR_BASE = 2147483647  # COLMAP's pair_id = id1 * PAIR_BASE + id2, id1 < id2
PIXEL_OFFSET = 0.5  # COLMAP puts a pixel's centre at eto's (OpenCV's) + 0.5


def pair_images(pair_id):
    """(id1, id2) of a pair id, id1 < id2."""
    return divmod(pair_id, PAIR_BASE)


def keypoints(db):
    """{image_id: [(x, y), ...]} of the keypoints table, in eto's pixels."""
    out = {}
    for image_id, rows, cols, data in db.execute("SELECT image_id, rows, cols, data FROM keypoints"):
        if not rows:
            out[image_id] = []
            continue
        f = struct.unpack(f"<{rows * cols}f", data)
        out[image_id] = [(f[r * cols] - PIXEL_OFFSET, f[r * cols + 1] - PIXEL_OFFSET)
                         for r in range(rows)]
    return out


def pair_rows(db, table="two_view_geometries"):
    """[(pair_id, id1, id2, [(keypoint1, keypoint2), ...])] of the table's pairs with rows, in
    its own order."""
    out = []
    for pair_id, rows, cols, data in db.execute(f"SELECT pair_id, rows, cols, data FROM {table}"):
        if rows <= 0:
            continue
        if cols != 2:
            sys.exit(f"{table}: pair {pair_id} has {cols} columns of matches, expected 2")
        flat = struct.unpack(f"<{2 * rows}I", data)
        out.append((pair_id, *pair_images(pair_id), list(zip(flat[0::2], flat[1::2]))))
    return out
