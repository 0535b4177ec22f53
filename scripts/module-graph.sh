#!/usr/bin/env bash
# Prints the folder-level include graph of src/eto (library code, tests and test helpers
# left out) and fails when it has a cycle: the layers of docs/ARCHITECTURE.md.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
python3 - <<'PY'
import pathlib, re, sys
edges = {}
for f in pathlib.Path("src/eto").rglob("*"):
    if f.suffix not in (".h", ".cc") or f.name.endswith("_test.cc"): continue
    src = f.parts[2]
    if src == "testing": continue
    for m in re.finditer(r'#include "eto/([a-z_]+)/', f.read_text()):
        dst = m.group(1)
        if dst != src: edges.setdefault(src, set()).add(dst)
for s in sorted(edges): print(f"{s:9} -> {' '.join(sorted(edges[s]))}")
state = {}
def visit(n, path):
    if state.get(n) == 1:
        print("module-graph: folder cycle: " + " -> ".join(path[path.index(n):] + [n]), file=sys.stderr); sys.exit(1)
    if state.get(n) == 2: return
    state[n] = 1
    for d in sorted(edges.get(n, ())): visit(d, path + [n])
    state[n] = 2
for n in sorted(edges): visit(n, [])
print("module-graph: no folder cycle")
PY
