#!/usr/bin/env bash
# The pipeline benchmark at 1 and 2 threads, alone and beside another busy process (a
# 2-thread `eto bench` loop, as a second program on the machine would be), under each thread
# policy: "adaptive" (the default: fewer threads while other processes keep cores busy),
# "fixed" (`--fixed-threads`) and "passive" (fixed, with OMP_WAIT_POLICY=PASSIVE): median ms
# per pair per configuration.
#   scripts/threads-table.sh PAIRS OUT [PRESETS=fast,default] [LIMIT=0] [POLICIES="adaptive fixed passive"]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[[ $# -ge 2 ]] || { echo "usage: $0 PAIRS OUT [PRESETS] [LIMIT]" >&2; exit 2; }
pairs=$1 out=$2 presets=${3:-fast,default} limit=${4:-0} policies=${5:-adaptive fixed passive}
eto=build/eto
[[ -x $eto ]] || { echo "$eto not found: run scripts/build.sh first" >&2; exit 1; }
mkdir -p "$out"
load_pid=
stop_load() {
  if [[ -n $load_pid ]]; then
    kill "$load_pid" 2>/dev/null || true
    wait "$load_pid" 2>/dev/null || true
  fi
  load_pid=
}
trap stop_load EXIT
for policy in $policies; do
  for busy in alone busy; do
    for threads in 1 2; do
      name=$policy-$busy-$threads
      if [[ $busy == busy ]]; then
        "$eto" --threads 2 bench --iters 1000000 --warmup 0 >/dev/null 2>&1 &
        load_pid=$!
        sleep 2
      fi
      env_args=() flags=()
      [[ $policy == passive ]] && env_args=(OMP_WAIT_POLICY=PASSIVE)
      [[ $policy != adaptive ]] && flags=(--fixed-threads)
      env "${env_args[@]}" "$eto" --threads "$threads" "${flags[@]}" bench --pipeline "$pairs" --methods eto,sift \
        --presets "$presets" --limit "$limit" --json "$out/$name.json" >"$out/$name.txt" 2>/dev/null
      stop_load
      echo "$name: $(grep -E '^  ' "$out/$name.txt" | sed 's/^  //' | tr '\n' ';')"
    done
  done
done
