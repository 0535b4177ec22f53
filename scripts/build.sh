#!/usr/bin/env bash
# Installs the Debian packages (first use), configures and builds eto into build/.
# Re-running is cheap: set-up and build are incremental. Build output goes to stderr.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
build="${ETO_BUILD_DIR:-$root/build}"
jobs="${ETO_BUILD_JOBS:-$(nproc)}"
if [ ! -f "$build/build.ninja" ]; then
  cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >&2
fi
cmake --build "$build" -j "$jobs" >&2
