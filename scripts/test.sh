#!/usr/bin/env bash
# The test command: set-up, the repository checks, build, then every test through ctest (one
# entry per test). Extra arguments go to ctest, e.g. `-L unit` (the fast ones), `-R Cli`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh" --tests
"$root/scripts/check-vocabulary.sh"
"$root/scripts/check-format.sh"
"$root/scripts/build.sh"
build="${ETO_BUILD_DIR:-$root/build}"
cd "$build"
exec ctest --output-on-failure --timeout 1200 "$@"
