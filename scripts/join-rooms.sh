#!/usr/bin/env bash
# Join folders written by `eto render-rooms` (with disjoint --first ranges) into one training
# set: OUT gets a link per room and the concatenated pair lists, so that a recipe's depth_root
# and depth_pairs name OUT. The rooms themselves are not copied.
#   scripts/join-rooms.sh OUT ROOMS_A ROOMS_B [...]
set -euo pipefail
if [[ $# -lt 3 ]]; then
  echo "usage: $0 OUT ROOMS_A ROOMS_B [...]  (folders written by eto render-rooms)" >&2
  exit 2
fi
out=$1; shift
mkdir -p "$out"
: > "$out/pairs.txt"
: > "$out/pairs_with_gt.txt"
for src in "$@"; do
  [[ -f "$src/pairs.txt" ]] || { echo "$src has no pairs.txt: not a folder written by eto render-rooms" >&2; exit 1; }
  abs=$(cd "$src" && pwd)
  for room in "$abs"/room_*; do
    name=$(basename "$room")
    if [[ -e "$out/$name" && "$(readlink -f "$out/$name")" != "$room" ]]; then
      echo "$name is in two of the folders: render them with disjoint --first ranges" >&2
      exit 1
    fi
    ln -sfn "$room" "$out/$name"
  done
  cat "$src/pairs.txt" >> "$out/pairs.txt"
  [[ -f "$src/pairs_with_gt.txt" ]] && cat "$src/pairs_with_gt.txt" >> "$out/pairs_with_gt.txt"
done
echo "$out: $(ls -d "$out"/room_* | wc -l) rooms, $(grep -cv '^#' "$out/pairs.txt") pairs"
