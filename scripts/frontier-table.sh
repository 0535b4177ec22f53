#!/usr/bin/env bash
# Time against accuracy on the held-apart validation sets, one row per pipeline configuration
# (the presets, and the default without one of its searches), SIFT in the same run:
#   scripts/frontier-table.sh MODEL OUT [THREADS=2] [CONFIGS]
# Sets: the three held-apart posed scenes (fountain-P11, dtu_scan65, juice_box; 151 pairs,
# `eval pose --scenes`, longer side 640) and the 200 wide synthetic pairs of
# recipes/eval-synthetic-wide.json (zoom 0.33-3, +-90 deg; generated first when missing).
# Each row: pooled AUC@5/10/20 and median / p90 ms per pair on the posed scenes, corner
# accuracy at 3 px and median / p90 ms on the wide pairs. CONFIGS: ';'-separated NAME=FLAGS
# (default below). Run it alone on a quiet machine: the times are part of the table. A
# configuration whose two reports are in OUT already is not run again (delete them to rerun).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/eval-args.sh
eval_args " [CONFIGS]" "$@"
configs=${4:-"fast=--preset fast;search, no rewarp=--set rewarp=off;rewarp, no search=--set view_search=off;default=--preset default;accurate, 1500 ms budget=--preset accurate --time-budget-ms 1500;SIFT=--method sift"}

[[ -f $sets/wide/pairs.txt ]] || $eto sample-pairs --config recipes/eval-synthetic-wide.json \
  --out "$sets/wide" --count 200 --validation --eval-list
scenes=$ETO_DATA/posed/fountain-P11,$ETO_DATA/posed/dtu_scan65,$ETO_DATA/posed/juice_box

IFS=';' read -ra rows <<<"$configs"
names=()
for row in "${rows[@]}"; do
  name=${row%%=*} flags=${row#*=}
  read -ra flag_words <<<"$flags"
  file=$(tr -c 'A-Za-z0-9\n' '-' <<<"$name")
  names+=("$name=$file")
  [[ -f $out/$file-posed.json && -f $out/$file-wide.json ]] && continue
  echo "== $name ($flags)" >&2
  method=(--method eto --model "$model")
  [[ " $flags " == *" --method "* ]] && method=()
  $eto --threads "$threads" eval pose --scenes "$scenes" --resize 640 "${method[@]}" \
    "${flag_words[@]}" --quiet --json "$out/$file-posed.json" >/dev/null
  $eto --threads "$threads" eval homography --pairs "$sets/wide/pairs.txt" "${method[@]}" \
    "${flag_words[@]}" --quiet --json "$out/$file-wide.json" >/dev/null
done

python3 - "$out" "${names[@]}" <<'PY'
import json, sys
out, rows = sys.argv[1], [a.split("=", 1) for a in sys.argv[2:]]
def p90(ms):
    ms = sorted(ms)
    return ms[min(len(ms) - 1, int(round(0.9 * (len(ms) - 1))))] if ms else float("nan")
print("| pipeline | posed 151: AUC@5/10/20 | posed ms: median / p90 | wide 200: at 3 px | wide ms: median / p90 |")
print("|---|---|---|---|---|")
for name, file in rows:
    p = json.load(open(f"{out}/{file}-posed.json"))
    w = json.load(open(f"{out}/{file}-wide.json"))
    auc = " / ".join(f"{p['auc'][t]:.2f}" for t in ("5", "10", "20"))
    pms = [r["match_ms"] for r in p["per_pair"]]
    wms = [r["match_ms"] for r in w["per_pair"]]
    print(f"| {name} | {auc} | {p['median_ms']:.0f} / {p90(pms):.0f} | "
          f"{w['corner_acc']['3']:.1f} % | {w['median_ms']:.0f} / {p90(wms):.0f} |")
PY
