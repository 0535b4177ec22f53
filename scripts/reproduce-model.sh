#!/usr/bin/env bash
# Reruns the recipe chain that made the shipped model (models/README.md), from a clean clone:
#   scripts/reproduce-model.sh DATA_ROOT OUT [--steps N] [--through K] [--threads T]
# DATA_ROOT holds train/ (the photos); OUT receives one run folder per step (the recipes'
# ${ETO_RUNS}), the generated rooms and, at the end, OUT/eto-small.etow with the shipped
# inference settings. About 13.4 hours on 2 CPU cores. Each step resumes where it stopped
# when the script is run again (its checkpoint), and a finished step is skipped.
#   --steps N    run each step for at most N steps (a quick check of the whole plumbing)
#   --through K  stop after step K (1-11)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
usage() { echo "usage: $0 DATA_ROOT OUT [--steps N] [--through K] [--threads T]" >&2; exit 2; }
[[ $# -ge 2 ]] || usage
data=$1 out=$2
shift 2
max_steps="" through=11 threads=2
while [[ $# -gt 0 ]]; do
  case $1 in
    --steps) max_steps=${2:?}; shift 2 ;;
    --through) through=${2:?}; shift 2 ;;
    --threads) threads=${2:?}; shift 2 ;;
    *) usage ;;
  esac
done
[[ -d $data/train ]] || { echo "$0: $data/train not found: DATA_ROOT must hold the training photos in train/" >&2; exit 2; }
eto="${ETO_BUILD_DIR:-$root/build}/eto"
[[ -x $eto ]] || "$root/scripts/build.sh"
mkdir -p "$out"
export ETO_DATA ETO_RUNS
ETO_DATA="$(cd "$data" && pwd)"
ETO_RUNS="$(cd "$out" && pwd)"

# step  recipe           steps the shipped chain trained (its recipe may ask for more)
chain=(
  "1 cpu-coarse 9900"
  "2 cpu-coarse-pos 6750"
  "3 cpu-fine 8800"
  "4 cpu-fine-m2 12000"
  "5 cpu-e2e-m2 9000"
  "6 cpu-e2e-layers 3250"
  "7 cpu-e2e-verify 5000"
  "8 cpu-e2e-320 2000"
  "9 cpu-e2e-384 1200"
  "10 cpu-e2e-448 800"
  "11 cpu-rooms-mix 2000"
)
for entry in "${chain[@]}"; do
  read -r step recipe steps <<<"$entry"
  (( step <= through )) || break
  [[ -n $max_steps ]] && (( max_steps < steps )) && steps=$max_steps
  run="$ETO_RUNS/$recipe"
  done_steps=0
  [[ -f $run/checkpoint/state.json ]] &&
    done_steps=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["step"])' "$run/checkpoint/state.json")
  if (( done_steps >= steps )); then
    echo "step $step ($recipe): done ($done_steps steps)"
    continue
  fi
  if [[ $recipe == cpu-rooms-mix && ! -f $ETO_RUNS/rooms/train/pairs.txt ]]; then
    echo "step $step: rendering the training rooms"
    "$eto" --threads "$threads" render-rooms --photos "$ETO_DATA/train" --out "$ETO_RUNS/rooms/train" \
      --rooms "${ETO_ROOMS:-600}" --size 512x384
  fi
  resume=()
  [[ -f $run/checkpoint/state.json ]] && resume=(--resume)
  echo "step $step ($recipe): steps $done_steps -> $steps"
  "$eto" --threads "$threads" train --config "$root/recipes/$recipe.json" --out "$run" "${resume[@]}" \
    --stop-after $(( steps - done_steps )) -q
done
if (( through >= 11 )); then
  "$eto" model set "$ETO_RUNS/cpu-rooms-mix/checkpoint/model.etow" --set coarse_threshold=0.3 \
    -o "$ETO_RUNS/eto-small.etow"
  echo "the chain's model: $ETO_RUNS/eto-small.etow"
fi
