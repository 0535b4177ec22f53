#!/usr/bin/env bash
# The test command: set-up, build, then the whole test suite (one binary). Extra arguments
# go to the test binary (e.g. --gtest_filter=Pairs.*).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh" --tests
"$root/scripts/build.sh"
build="${ETO_BUILD_DIR:-$root/build}"
exec "$build/eto_tests" "$@"
