#!/usr/bin/env bash
# Installs the Debian packages (first use), configures and builds eto into build/.
# Re-running is cheap: set-up and build are incremental. Build output goes to stderr.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
build="${ETO_BUILD_DIR:-$root/build}"
jobs="${ETO_BUILD_JOBS:-$(nproc)}"
if [ ! -f "$build/build.ninja" ]; then
  # The Python package is built for Debian's python3 (whose numpy the setup installs), not for
  # another interpreter that comes first on PATH.
  python=()
  [ -x /usr/bin/python3 ] && python=(-DPython_EXECUTABLE=/usr/bin/python3)
  cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release "${python[@]}" >&2
fi
cmake --build "$build" -j "$jobs" >&2
