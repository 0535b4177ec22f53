# Sourced by scripts/held-apart.sh and scripts/rooms-replication.sh: their common arguments
# (MODEL OUT [THREADS]) and paths. Sets model, out, threads, eto, photos, sets; creates OUT.
#   eval_args "USAGE_TAIL" "$@"
eval_args() {
  local usage=$1
  shift
  if [[ $# -lt 2 ]]; then
    echo "usage: $0 MODEL.etow OUT_FOLDER [THREADS=2]$usage" >&2
    exit 2
  fi
  model=$1 out=$2 threads=${3:-2}
  eto=build/eto
  # The data root (train/, eval/, posed/) the recipes name as ${ETO_DATA}.
  ETO_DATA=$(realpath -m "${ETO_DATA:-../shared/data}")
  export ETO_DATA
  photos=${ETO_PHOTOS:-$ETO_DATA/train}
  sets=${ETO_EVALSETS:-build/evalsets}
  [[ -x $eto ]] || { echo "$eto not found: run scripts/build.sh first" >&2; exit 1; }
  [[ -f $model ]] || { echo "model file $model not found" >&2; exit 1; }
  mkdir -p "$out"
}
