#!/usr/bin/env bash
# GPU measurements for the foundation issue, run on the device machine after .gpu/install.sh.
#   bash tools/gpu/foundation.sh bench 1024 4096    env-steps/s with and without cameras
#   bash tools/gpu/foundation.sh cameras 4096       render-setting variants
#   bash tools/gpu/foundation.sh tests              kernel tests (numpy references) on cuda:0
# Logs and JSON go to $OUT (the device tool brings them back).
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
out=${OUT:-/tmp/out}
mkdir -p "$out"
mode=$1; shift
if [ "$mode" = tests ]; then
  GAMMA_TEST_DEVICE=cuda:0 python -m pytest -q -p no:cacheprovider tests/test_kernels.py tests/test_roi.py tests/test_oracle.py 2>&1 \
    | tee "$out/tests_cuda.log"
  exit "${PIPESTATUS[0]}"
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
git log -1 --format=%H 2>/dev/null | tee "$out/commit.txt"
for n in "$@"; do
  if [ "$mode" = bench ]; then
    python tools/bench_env.py env.num_envs="$n" bench.steps=100 bench.out="$out" hydra.run.dir="$out/hydra_$n" 2>&1 \
      | grep --line-buffered -v "^Module \|linesearch\|To disable the print" | tee "$out/bench_$n.log"
  else
    python tools/gpu/camera_variants.py env.num_envs="$n" hydra.run.dir="$out/hydra_cam_$n" 2>&1 \
      | grep --line-buffered -v "^Module \|linesearch\|To disable the print" | tee "$out/cameras_$n.log"
  fi
done
