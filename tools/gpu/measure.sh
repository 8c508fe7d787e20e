#!/usr/bin/env bash
# GPU measurements (perception, fusion, training), run on the device machine after .gpu/install.sh.
#   bash tools/gpu/measure.sh tests            RoI, antipodal, oracle, fusion and sim kernel tests on cuda:0
#   bash tools/gpu/measure.sh fusion-bench     tools/bench_fusion.py, 4096 worlds x 64 grasps
#   bash tools/gpu/measure.sh perception-bench N  tools/bench_perception.py: RoI + antipodal, N worlds, analytic depth
#   bash tools/gpu/measure.sh predictor N      tools/eval_predictor.py antipodal with N worlds (N views)
#   bash tools/gpu/measure.sh fusion-eval N    tools/eval_fusion.py with N worlds
#   bash tools/gpu/measure.sh bench N          tools/bench_env.py with N worlds
# Training runs: tools/gpu/train_runs.sh (side by side, wall budget, resumed on the next call).
# Several modes may follow each other: bash tools/gpu/measure.sh tests fusion-bench predictor 4096
# Logs and JSON go to $OUT (the device tool brings them back).
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
out=${OUT:-/tmp/out}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader > "$out/gpu.txt"
git log -1 --format=%H > "$out/commit.txt" 2>/dev/null
filter() { grep --line-buffered -v "^Module \|linesearch\|To disable the print"; }
status=0
while [ $# -gt 0 ]; do
  mode=$1; shift
  case "$mode" in
    tests)
      GAMMA_TEST_DEVICE=cuda:0 timeout 300 python -m pytest -q -p no:cacheprovider tests/test_kernels.py tests/test_roi.py \
        tests/test_oracle.py tests/test_antipodal.py tests/test_fusion.py tests/test_success.py tests/test_rewards.py 2>&1 \
        | grep --line-buffered -v "^Module " | tee "$out/tests_cuda.log" | tail -15
      [ "${PIPESTATUS[0]}" = 0 ] || status=1 ;;
    fusion-bench)
      timeout 200 python tools/bench_fusion.py num_envs=4096 grasps_per_env=64 device=cuda out="$out" \
        hydra.run.dir="$out/hydra_bf" 2>&1 | filter | tail -5 | tee "$out/bench_fusion.log" ;;
    perception-bench)
      n=$1; shift
      timeout 200 python tools/bench_perception.py env.num_envs="$n" device=cuda bench.out="$out" \
        hydra.run.dir="$out/hydra_bp" 2>&1 | filter | tail -3 | tee "$out/bench_perception.log" ;;
    predictor)
      n=$1; shift
      timeout 400 python tools/eval_predictor.py env.num_envs="$n" eval.views="$n" eval.out="$out/predictor_$n" \
        hydra.run.dir="$out/hydra_pred" 2>&1 | filter | grep --line-buffered -v "views:" | tail -16 | tee "$out/predictor_$n.log"
      cp "$out/predictor_$n/predictor.json" "$out/predictor_$n.json" 2>/dev/null; rm -rf "$out/predictor_$n" ;;
    fusion-eval)
      n=$1; shift
      timeout 400 python tools/eval_fusion.py env.num_envs="$n" eval_fusion.out="$out/fusion_$n" \
        hydra.run.dir="$out/hydra_fe" 2>&1 | filter | grep --line-buffered -v "approach:" | tail -10 | tee "$out/fusion_eval_$n.log"
      cp "$out/fusion_$n"/* "$out/" 2>/dev/null; rm -rf "$out/fusion_$n" ;;
    bench)
      n=$1; shift
      timeout 300 python tools/bench_env.py env.num_envs="$n" bench.steps=100 bench.out="$out" hydra.run.dir="$out/hydra_$n" 2>&1 \
        | filter | tail -6 | tee "$out/bench_$n.log" ;;
    *) echo "unknown mode $mode"; exit 2 ;;
  esac
  rm -rf "$out"/hydra_*
done
exit $status
