#!/usr/bin/env bash
# The pipeline benchmark on the evaluation sets and the held-apart posed scenes: median and
# 90th-percentile time per pair, per method and preset, per stage (`eto bench --pipeline`),
# SIFT timed in the same run. Run alone on a quiet machine.
#   scripts/pipeline-table.sh OUT [THREADS=2] [PRESETS=fast,default,accurate,pose]
# Data root: ${ETO_DATA:-../shared/data} (eval/homography, eval/pose/scannet_sample, posed/).
# The posed set is the three validation scenes (fountain-P11, dtu_scan65, juice_box); the
# accurate preset (several seconds a pair) is left out there unless PRESETS names it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[[ $# -ge 1 ]] || { echo "usage: $0 OUT [THREADS=2] [PRESETS]" >&2; exit 2; }
out=$1 threads=${2:-2} presets=${3:-fast,default,accurate,pose}
data=$(realpath -m "${ETO_DATA:-../shared/data}")
eto=build/eto
[[ -x $eto ]] || { echo "$eto not found: run scripts/build.sh first" >&2; exit 1; }
mkdir -p "$out"

posed_pairs=$out/posed-validation-pairs.txt
: >"$posed_pairs"
for scene in fountain-P11 dtu_scan65 juice_box; do
  awk -v s="$scene" '!/^#/ && NF >= 2 { print s "/" $1, s "/" $2 }' \
    "$data/posed/$scene/pairs_with_gt.txt" >>"$posed_pairs"
done

run() {  # NAME PAIRS PRESETS [more bench flags]
  local name=$1 pairs=$2 p=$3
  shift 3
  echo "== $name"
  "$eto" --threads "$threads" bench --pipeline "$pairs" --methods eto,sift --presets "$p" \
    --json "$out/$name.json" "$@" | tee "$out/$name.txt"
}
run homography "$data/eval/homography/pairs.txt" "$presets"
run scannet "$data/eval/pose/scannet_sample/scannet_sample_pairs_with_gt.txt" "$presets"
posed_presets=${3:-fast,default,pose}
run posed-validation "$posed_pairs" "$posed_presets" --images "$data/posed"
