#!/usr/bin/env bash
# Fails when a tracked text file speaks of the project's history instead of the product:
# numbered work periods, numbered work items, "today", dated entries, "for the record",
# or a design document outside the repository. History lives in git.
#   scripts/check-vocabulary.sh        check the tracked files of this checkout
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
self="scripts/check-vocabulary.sh"
# Each pattern is an extended regular expression, matched case-insensitively.
patterns=(
  '\bsessions? #?[0-9]'
  '\b(this|last|next|previous|earlier|later) session'
  '\btoday'
  '\b(yesterday|tonight)\b'
  '\b(issue|ticket|work item|task)s? #?[0-9]'
  '\bitems? [0-9]+\b'
  '\b20[0-9]{2}-[01][0-9]-[0-3][0-9]\b'
  'for the record'
  'DESIGN\.md'
)
mapfile -t files < <(git ls-files | grep -v -x -F "$self" | while read -r f; do
  [ -f "$f" ] && grep -Iq . "$f" 2>/dev/null && printf '%s\n' "$f"; done)
status=0
for p in "${patterns[@]}"; do
  if out=$(grep -n -i -E -H -- "$p" "${files[@]}" 2>/dev/null); then
    while IFS= read -r line; do printf '%s   [pattern: %s]\n' "$line" "$p"; done <<<"$out"
    status=1
  fi
done
if [ $status -ne 0 ]; then
  echo "check-vocabulary: the lines above speak of the project's history; say what the product does instead (history lives in git)" >&2
else
  echo "check-vocabulary: ${#files[@]} tracked text files, no lab vocabulary"
fi
exit $status
