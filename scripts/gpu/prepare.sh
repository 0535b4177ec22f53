#!/usr/bin/env bash
# Run HERE (the Debian machine, after scripts/build.sh): puts into .gpu/ (ignored by git) what
# the torch-only GPU build and its training need, sized to travel with the device tool
# (64 MiB for the whole working tree): the header-only libraries (CLI11, nlohmann-json, fmt,
# Eigen) and the training photos as JPEG at a reduced size.
#   scripts/gpu/prepare.sh [PHOTO_FOLDER]      (default ../shared/data/train)
# ETO_GPU_PHOTO_SIDE (shorter side, default 192) and ETO_GPU_JPEG_QUALITY (default 80) set
# the photos' size. Then see docs/GPU.md.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="$root/.gpu"
photos="${1:-$root/../shared/data/train}"
side="${ETO_GPU_PHOTO_SIDE:-192}"
quality="${ETO_GPU_JPEG_QUALITY:-80}"
rm -rf "$out"
mkdir -p "$out/include/eigen3"
cp -r /usr/include/CLI /usr/include/nlohmann /usr/include/fmt "$out/include/"
cp -r /usr/include/eigen3/Eigen "$out/include/eigen3/"
"$root/build/eto" pack-photos --photos "$photos" --jpeg-dir "$out/photos" \
  --cache-side "$side" --jpeg-quality "$quality"
du -sh "$out/include" "$out/photos"
# What travels: tracked files, untracked files git does not ignore, and .gpu (carried).
tracked=$(cd "$root" && git ls-files -z | xargs -0 du -cb 2>/dev/null | tail -1 | cut -f1)
untracked=$(cd "$root" && git ls-files -z --others --exclude-standard | xargs -0 -r du -cb 2>/dev/null | tail -1 | cut -f1)
carried=$(du -sb "$out" | cut -f1)
total=$(( tracked + ${untracked:-0} + carried ))
echo "travels: $(( total / 1048576 )) MiB of the 64 MiB limit (tracked $(( tracked / 1048576 )), untracked $(( ${untracked:-0} / 1048576 )), .gpu $(( carried / 1048576 )))"
if [ "$total" -gt $(( 62 * 1048576 )) ]; then
  echo "prepare.sh: too large for the device tool: lower ETO_GPU_PHOTO_SIDE / ETO_GPU_JPEG_QUALITY" >&2
  exit 1
fi
