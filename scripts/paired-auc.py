#!/usr/bin/env python3
"""Paired comparison of two models' pose AUC on the same pairs, with a bootstrap over pairs.

Reads `eto eval pose --json` reports of a candidate and a baseline on one or more sets of
pairs, checks that each set has the same pairs in both, and prints per set and pooled over
all sets (the concatenated errors) the AUC at one threshold of both models and their
difference, with percentiles of the pooled difference over bootstrap resamples of the pairs
(resampled within each set; a pair keeps both models' errors, so the spread is that of the
difference, not of each AUC alone). The AUC is eto's (src/eto/eval/metrics.cc,
CumulativeAuc): a pair without a pose counts as an infinite error.

  scripts/paired-auc.py [--threshold 20] [--resamples 2000] [--seed 17] \
      NAME=CANDIDATE.json,BASELINE.json [NAME=...]

A report of several methods (`eto eval pose --method eto,sift --json F`) is named as F@METHOD.
"""
import argparse
import json
import math
import random
import sys


def cumulative_auc(errors, threshold):
    """The area under the recall-of-pose-error curve up to threshold, over threshold."""
    if not errors:
        return 0.0
    errors = sorted(errors)
    n = float(len(errors))
    area = prev_e = prev_r = 0.0
    for k, e in enumerate(errors):
        if not e < threshold:
            break
        r = (k + 1) / n
        area += 0.5 * (r + prev_r) * (e - prev_e)
        prev_e, prev_r = e, r
    area += prev_r * (threshold - prev_e)
    return area / threshold


def pose_errors(spec):
    """FILE.json, or FILE.json@METHOD for a report of several methods (`--method eto,sift`)."""
    path, _, method = spec.partition("@")
    with open(path) as f:
        report = json.load(f)
    if isinstance(report, list):
        named = [r for r in report if r.get("method") == method] if method else report
        if len(named) != 1:
            methods = ", ".join(str(r.get("method")) for r in report)
            sys.exit(f"{spec}: a report of several methods ({methods}): name one as {path}@METHOD")
        report = named[0]
    elif method and report.get("method") != method:
        sys.exit(f"{spec}: the report is of method {report.get('method')}, not {method}")
    rows = report.get("per_pair")
    if rows is None:
        sys.exit(f"{path}: no per_pair rows: write it with `eto eval pose --json FILE`")
    out = {}
    for r in rows:
        if "pose_error_deg" not in r:
            sys.exit(f"{path}: a per_pair row without pose_error_deg: not an `eto eval pose` report")
        e = r["pose_error_deg"]
        # Scenes of a pooled report (`--scenes`) may share image names.
        key = (r.get("scene", ""), r["image0"], r["image1"])
        if key in out:
            sys.exit(f"{path}: the pair {' '.join(key).strip()} is in the report twice")
        out[key] = math.inf if e is None else float(e)
    return out, report.get("auc", {})


def percentile(sorted_values, q):
    i = min(len(sorted_values) - 1, max(0, int(round(q / 100.0 * (len(sorted_values) - 1)))))
    return sorted_values[i]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("sets", nargs="+", help="NAME=CANDIDATE.json,BASELINE.json")
    p.add_argument("--threshold", type=float, default=20.0, help="AUC threshold, degrees")
    p.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples")
    p.add_argument("--seed", type=int, default=17, help="bootstrap seed")
    a = p.parse_args()
    if a.threshold <= 0 or a.resamples < 1:
        sys.exit("--threshold must be positive and --resamples at least 1")

    sets = []
    for spec in a.sets:
        name, sep, files = spec.partition("=")
        cand_path, sep2, base_path = files.partition(",")
        if not sep or not sep2 or not cand_path or not base_path:
            sys.exit(f"'{spec}': expected NAME=CANDIDATE.json,BASELINE.json")
        (cand, cand_auc), (base, base_auc) = pose_errors(cand_path), pose_errors(base_path)
        # Our AUC must be the report's own where it has this threshold.
        for errors, auc, path in ((cand, cand_auc, cand_path), (base, base_auc, base_path)):
            key = f"{a.threshold:g}"
            mine = 100.0 * cumulative_auc(list(errors.values()), a.threshold)
            if key in auc and abs(auc[key] - mine) > 1e-6:
                sys.exit(f"{path}: AUC@{key} recomputed {mine:.6f}, report says {auc[key]:.6f}")
        if set(cand) != set(base):
            sys.exit(f"{name}: the two reports have different pairs ({len(cand)} vs {len(base)})")
        keys = sorted(cand)
        sets.append((name, [(cand[k], base[k]) for k in keys]))

    t = a.threshold

    def auc_pair(rows):
        return (100.0 * cumulative_auc([c for c, _ in rows], t),
                100.0 * cumulative_auc([b for _, b in rows], t))

    print(f"AUC@{t:g}          pairs   candidate   baseline   difference")
    for name, rows in sets:
        c, b = auc_pair(rows)
        print(f"{name:<16} {len(rows):5d}   {c:9.2f}   {b:8.2f}   {c - b:+10.2f}")
    pooled = [r for _, rows in sets for r in rows]
    c, b = auc_pair(pooled)
    print(f"{'pooled':<16} {len(pooled):5d}   {c:9.2f}   {b:8.2f}   {c - b:+10.2f}")

    rng = random.Random(a.seed)
    diffs = []
    for _ in range(a.resamples):
        sample = []
        for _, rows in sets:
            sample.extend(rows[rng.randrange(len(rows))] for _ in range(len(rows)))
        sc, sb = auc_pair(sample)
        diffs.append(sc - sb)
    diffs.sort()
    print(f"pooled difference over {a.resamples} paired bootstrap resamples (seed {a.seed}): "
          f"5th percentile {percentile(diffs, 5):+.2f}, median {percentile(diffs, 50):+.2f}, "
          f"95th percentile {percentile(diffs, 95):+.2f}")


if __name__ == "__main__":
    main()
