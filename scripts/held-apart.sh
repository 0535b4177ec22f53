#!/usr/bin/env bash
# The held-apart sets a model is decided on (models/README.md), for one model file:
#   (b) `eto validate` on 600 synthetic pairs of recipes/cpu-e2e-448.json (448x448),
#   (c) 200 eval-synthetic pairs (640x480) and 200 wide ones (zoom 0.33-3, +-90 deg, tilt 0.45),
#   (d) 106 generated room pairs with depth and pose (640x480),
#   (f) the first 100 of 200 strongly foreshortened pairs (eval-synthetic-tilt: tilt up to 6, 640x480),
# all made from the photos training holds apart (every 20th). Missing sets are generated first
# (~8 min). Writes each command's output into OUT and prints one summary line per set.
#   scripts/held-apart.sh MODEL OUT [THREADS]      (run from the repository root, after scripts/build.sh)
set -euo pipefail
source "$(dirname "$0")/eval-args.sh"
eval_args "" "$@"

[[ -f $sets/std/pairs.txt ]] || $eto sample-pairs --config recipes/eval-synthetic.json \
  --out "$sets/std" --count 200 --validation --eval-list
[[ -f $sets/wide/pairs.txt ]] || $eto sample-pairs --config recipes/eval-synthetic-wide.json \
  --out "$sets/wide" --count 200 --validation --eval-list
[[ -f $sets/tilt/pairs.txt ]] || $eto sample-pairs --config recipes/eval-synthetic-tilt.json \
  --out "$sets/tilt" --count 200 --validation --eval-list
[[ -f $sets/tilt/pairs100.txt ]] || head -101 "$sets/tilt/pairs.txt" > "$sets/tilt/pairs100.txt"
[[ -f $sets/rooms/pairs_with_gt.txt ]] || $eto --threads "$threads" render-rooms --photos "$photos" \
  --out "$sets/rooms" --rooms 24 --validation --seed 1 --pairs-per-room 5

$eto --threads "$threads" validate --config recipes/cpu-e2e-448.json --model "$model" --pairs 600 \
  > "$out/validate.json" 2> "$out/validate.err"
for list in std/pairs wide/pairs tilt/pairs100; do
  $eto --threads "$threads" eval homography --pairs "$sets/$list.txt" --method eto --model "$model" \
    --quiet > "$out/${list%%/*}.txt"
done
$eto --threads "$threads" eval pose --pairs "$sets/rooms/pairs_with_gt.txt" --method eto --model "$model" \
  --quiet > "$out/rooms.txt"

python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
v = json.load(open(f"{out}/validate.json"))
print(f"(b) validate 600 (448x448)  <1/3/5 px {v['corner_acc_1']:.1f} / {v['corner_acc_3']:.1f} / "
      f"{v['corner_acc_5']:.1f} %, pt acc {v['point_acc_1px']:.1f} %, {v['mean_matches']:.0f} matches")
for s, name in (("std", "(c) eval-synthetic 200"), ("wide", "    wide 200          "),
                ("tilt", "(f) tilt 100          ")):
    row = [l.split() for l in open(f"{out}/{s}.txt") if l.startswith("ALL")][0]
    print(f"{name}      <1/3/5 px {row[2]} / {row[3]} / {row[4]}, pt acc {row[5]}, "
          f"{row[6]} matches, {row[7]} ms")
lines = [l.split() for l in open(f"{out}/rooms.txt") if l.strip()]
row = lines[[i for i, l in enumerate(lines) if l[0] == "AUC@5"][0] + 1]
print(f"(d) rooms 106               AUC@5/10/20 {row[0]} / {row[1]} / {row[2]}, P@1px / P@5px "
      f"{row[3]} / {row[4]}, {row[5]} matches, {row[6]} ms")
PY
