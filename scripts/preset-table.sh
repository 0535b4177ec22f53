#!/usr/bin/env bash
# The presets' accuracy and time on held-apart sets (README.md's preset table), with SIFT in
# the same run, for one model file:
#   scripts/preset-table.sh MODEL OUT [THREADS=2]   (from the repository root, after scripts/build.sh)
# Sets (made from the photos training holds apart; generated first when missing, as
# scripts/held-apart.sh makes them): the first 100 eval-synthetic pairs (training ranges,
# 640x480), the first 100 strongly foreshortened pairs (eval-synthetic-tilt) and 106 generated
# room pairs (640x480, pose). Writes each report into OUT and prints one row per preset.
set -euo pipefail
source "$(dirname "$0")/eval-args.sh"
eval_args "" "$@"

[[ -f $sets/std/pairs.txt ]] || $eto sample-pairs --config recipes/eval-synthetic.json \
  --out "$sets/std" --count 200 --validation --eval-list
[[ -f $sets/std/pairs100.txt ]] || head -101 "$sets/std/pairs.txt" > "$sets/std/pairs100.txt"
[[ -f $sets/tilt/pairs.txt ]] || $eto sample-pairs --config recipes/eval-synthetic-tilt.json \
  --out "$sets/tilt" --count 200 --validation --eval-list
[[ -f $sets/tilt/pairs100.txt ]] || head -101 "$sets/tilt/pairs.txt" > "$sets/tilt/pairs100.txt"
[[ -f $sets/rooms/pairs_with_gt.txt ]] || $eto --threads "$threads" render-rooms --photos "$photos" \
  --out "$sets/rooms" --rooms 24 --validation --seed 1 --pairs-per-room 5

for preset in fast default accurate pose sift; do
  method=(--method eto --model "$model" --preset "$preset")
  [[ $preset == sift ]] && method=(--method sift)
  for set in std tilt; do
    $eto --threads "$threads" eval homography --pairs "$sets/$set/pairs100.txt" "${method[@]}" \
      --quiet --json "$out/$preset-$set.json" > /dev/null
  done
  $eto --threads "$threads" eval pose --pairs "$sets/rooms/pairs_with_gt.txt" "${method[@]}" \
    --quiet --json "$out/$preset-rooms.json" > /dev/null
done

python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
print("| preset | synthetic 100: <1/3/5 px, pt acc, median ms | tilted 100: <1/3/5 px, pt acc, median ms | rooms 106: AUC@5/10/20, median ms |")
print("|---|---|---|---|")
for p in ("fast", "default", "accurate", "pose", "sift"):
    cells = []
    for s in ("std", "tilt"):
        r = json.load(open(f"{out}/{p}-{s}.json"))
        a = r["corner_acc"]
        cells.append(f"{a['1']:.0f} / {a['3']:.0f} / {a['5']:.0f} %, {r['point_acc_1px']:.1f} %, "
                     f"{r['median_ms']:.0f}")
    q = json.load(open(f"{out}/{p}-rooms.json"))
    u = q["auc"]
    cells.append(f"{u['5']:.1f} / {u['10']:.1f} / {u['20']:.1f}, {q['median_ms']:.0f}")
    print(f"| {p if p != 'sift' else 'SIFT'} | " + " | ".join(cells) + " |")
PY
