#!/usr/bin/env bash
# The three large held-apart room sets (docs/EXPERIMENTS.md: rep-*), for one model file:
# rep-rooms, rep-blur (rooms-blur's camera degradations) and rep-clutter (rooms-clutter's
# boxes), 48 rooms each (~650 pairs in all, 640x480), textured with the photos training holds
# apart. Missing sets are rendered first (~3 min). Writes one `eto eval pose --json` report per
# set into OUT (~12 min on 2 cores); compare two models' OUT folders with
#   scripts/paired-auc.py rep-rooms=A/rep-rooms.json,B/rep-rooms.json rep-blur=... rep-clutter=...
# (or scripts/rooms-replication.sh --compare A B).
#   scripts/rooms-replication.sh MODEL OUT [THREADS]   (run from the repository root, after scripts/build.sh)
set -euo pipefail
sets_list=(rep-rooms rep-blur rep-clutter)
if [[ ${1:-} == --compare ]]; then
  [[ $# -eq 3 ]] || { echo "usage: $0 --compare CANDIDATE_OUT BASELINE_OUT" >&2; exit 2; }
  args=()
  for s in "${sets_list[@]}"; do args+=("$s=$2/$s.json,$3/$s.json"); done
  exec python3 "$(dirname "$0")/paired-auc.py" "${args[@]}"
fi
source "$(dirname "$0")/eval-args.sh"
eval_args "   or   $0 --compare CANDIDATE_OUT BASELINE_OUT" "$@"

render() {  # NAME SEED [OPTIONS...]
  local name=$1 seed=$2
  shift 2
  [[ -f $sets/$name/pairs_with_gt.txt ]] || $eto --threads "$threads" render-rooms --photos "$photos" \
    --out "$sets/$name" --rooms 48 --validation --seed "$seed" --pairs-per-room 5 "$@"
}
render rep-rooms 21
render rep-blur 22 --defocus-max 2 --motion-blur-max 8 --noise-max 4
render rep-clutter 23 --boxes-min 12 --boxes-max 30 --box-min 0.15 --box-max 0.6 --plain-share 0.35

for s in "${sets_list[@]}"; do
  $eto --threads "$threads" eval pose --pairs "$sets/$s/pairs_with_gt.txt" --method eto \
    --model "$model" --quiet --json "$out/$s.json" > "$out/$s.txt"
  printf '%-12s %s\n' "$s" "$(grep -A1 AUC@5 "$out/$s.txt" | tail -1)"
done
