#!/usr/bin/env bash
# GPU measurements for the foundation issue, run on the device machine after .gpu/install.sh.
#   bash tools/gpu/foundation.sh 1024 4096      (world counts to benchmark, in order)
# Logs and JSON go to $OUT (the device tool brings them back).
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
out=${OUT:-/tmp/out}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
for n in "$@"; do
  python tools/bench_env.py env.num_envs="$n" bench.steps=100 bench.out="$out" hydra.run.dir="$out/hydra_$n" 2>&1 \
    | grep -v "^Module " | tee "$out/bench_$n.log"
done
