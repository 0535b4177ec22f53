#!/usr/bin/env bash
# Run THERE (the GPU machine: PyTorch with CUDA, cmake and ninja from pip; no Debian
# packages), from the repository root, with .gpu/ carried (scripts/gpu/prepare.sh):
#   scripts/gpu/run.sh
# 1. builds the torch-only eto against PyTorch's libtorch (build-gpu/),
# 2. packs the carried JPEGs into .gpu/photos.etop (Pillow),
# 3. `eto bench --device cuda` on every variant at 640x480 -> $OUT/bench_gpu.json,
# 4. trains full-m2 end to end for ETO_GPU_E2E_S seconds (default 420) from the committed
#    best model (recipes/gpu-e2e.json) -> $OUT/e2e; or, with ETO_GPU_PLAN=stages, the coarse
#    stage for ETO_GPU_COARSE_S seconds (default 240) from the committed coarse checkpoint,
#    then the fine stage for ETO_GPU_FINE_S seconds (default 180) from that (gpu-coarse.json /
#    gpu-fine.json) -> $OUT/coarse, $OUT/fine. Checkpoints keep their weights, state and log,
#    not the optimizer state (to fit the file limits).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
OUT="${OUT:-/tmp/eto-gpu-out}"
mkdir -p "$OUT"
py="$(command -v python3)"
torch_prefix="$("$py" -c 'import torch; print(torch.utils.cmake_prefix_path)')"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
start=$(date +%s)
cmake -S . -B build-gpu -G Ninja -DCMAKE_BUILD_TYPE=Release -DETO_WITH_OPENCV=OFF \
  -DETO_HEADERS="$root/.gpu/include" -DCMAKE_PREFIX_PATH="$torch_prefix" > "$OUT/cmake.log" 2>&1 \
  || { tail -40 "$OUT/cmake.log"; exit 1; }
cmake --build build-gpu -j "$(nproc)" > "$OUT/build.log" 2>&1 || { tail -60 "$OUT/build.log"; exit 1; }
echo "built in $(( $(date +%s) - start )) s"
"$py" scripts/gpu/pack_photos.py .gpu/photos .gpu/photos.etop
build-gpu/eto bench --device cuda --size 640x480 \
  --variants full,full-m2,uni-noseg,basic,base32-h,base32-noh,base8,base8-basic --json "$OUT/bench_gpu.json"
build-gpu/eto bench --device cuda --size 640x480 --network paper --variants full,base8-basic \
  --json "$OUT/bench_gpu_paper.json"
train() {  # stage seconds out [init]
  local recipe="recipes/gpu-$1.json"
  if [ -n "${4:-}" ]; then
    # A copy of the recipe next to it (its relative paths stay valid) with the new init.
    "$py" -c "import json,sys; r=json.load(open(sys.argv[1])); r['init']=sys.argv[2]; json.dump(r, open(sys.argv[3],'w'))" \
      "$recipe" "$4" "recipes/gpu-$1.run.json"
    recipe="recipes/gpu-$1.run.json"
  fi
  timeout -s TERM "$2" build-gpu/eto train --config "$recipe" --out "$3" || true
  rm -f "$3/checkpoint/optimizer.pt"
  tail -2 "$3/log.jsonl" || true
}
if [ "${ETO_GPU_PLAN:-e2e}" = stages ]; then
  train coarse "${ETO_GPU_COARSE_S:-240}" "$OUT/coarse"
  train fine "${ETO_GPU_FINE_S:-180}" "$OUT/fine" "$OUT/coarse/checkpoint/model.etow"
else
  train e2e "${ETO_GPU_E2E_S:-420}" "$OUT/e2e"
fi
echo "total $(( $(date +%s) - start )) s"
