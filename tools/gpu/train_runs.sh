#!/usr/bin/env bash
# Several training runs side by side on one GPU, each resumed from its own latest checkpoint when one
# exists, so that the same call continues them in the next 10-minute slot. Run after .gpu/install.sh.
#   bash tools/gpu/train_runs.sh WALL_S NUM_ENVS "NAME:OVERRIDES" ["NAME:OVERRIDES" ...]
#   bash tools/gpu/train_runs.sh 540 1024 "gamma:reward=o2g" "reachmm:reward=reach" "nofusion:fusion=no_fusion"
# rsl-rl imports GitPython, which the GPU machine lacks and ../shared/hooks/gpu-prep does not pack,
# and a fresh machine compiles Warp's kernels first (about 6 min cold, 1 min from a cache built on
# the CPU machine): `bash tools/gpu/bundle.sh make` packs both into .gpu/bundle after gpu-prep, and
# `bash tools/gpu/bundle.sh install` in the call that carries the last piece installs everything.
# A second call on the still-warm machine resumes every run from its latest
# checkpoint.
# Run folders: outputs/gpu_runs/NAME (kept on the machine between calls). $OUT/NAME.tgz holds the log,
# the TensorBoard events, the latest checkpoint and the policy metadata: one archive per run, because
# the device tool brings back only a few files per call.
# Nothing outside git survives a session: commit a run that results come from, as
# checkpoints/<robot>/<run>/{model_<it>.pt,train_config.yaml,policy_meta.json} (a few MB), and its
# scalars under docs/bench/ (the 355-iteration runs of docs/RESULTS.md were lost that way). A run
# with no checkpoint on the machine resumes from its committed one (checkpoints/${ROBOT:-b1z1}/NAME).
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
out=${OUT:-/tmp/out}
wall=$1; envs=$2; shift 2
mkdir -p "$out" outputs/gpu_runs
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader > "$out/gpu.txt"
git log -1 --format=%H > "$out/commit.txt" 2>/dev/null
latest() { ls "$1"/model_*.pt 2>/dev/null | sed 's/.*model_\([0-9]*\)\.pt/\1 &/' | sort -n | tail -1 | cut -d' ' -f2; }
pids=()
for spec in "$@"; do
  name=${spec%%:*}; overrides=${spec#*:}
  dir=outputs/gpu_runs/$name; mkdir -p "$dir" "$out/$name"
  # A fresh machine starts from the committed checkpoint of the run, if there is one.
  committed=checkpoints/${ROBOT:-b1z1}/$name
  if [ -z "$(latest "$dir")" ] && [ -n "$(latest "$committed")" ]; then
    cp "$(latest "$committed")" "$dir/"; echo "$name: seeded from $(latest "$committed")"
  fi
  resume=$(latest "$dir"); extra=()
  [ -n "$resume" ] && extra=("train.resume=$resume")
  echo "$name: $overrides ${extra[*]}"
  # shellcheck disable=SC2086
  python train.py env.num_envs="$envs" train.log_dir="$dir" train.max_wall_s="$wall" train.runner.save_interval=25 \
    hydra.run.dir="$dir/hydra" $overrides "${extra[@]}" > "$out/$name/train.log" 2>&1 &
  pids+=($!)
  sleep 5
done
status=0
for pid in "${pids[@]}"; do wait "$pid" || status=1; done
for spec in "$@"; do
  name=${spec%%:*}; dir=outputs/gpu_runs/$name
  grep -a "^built\|^resumed\|^stopped\|^saved\|Error" "$out/$name/train.log" | sed "s/^/$name: /"
  grep -a "^it " "$out/$name/train.log" | tail -2 | sed "s/^/$name: /"
  cp "$(latest "$dir")" "$dir"/events.out.tfevents.* "$dir"/policy_meta.json "$dir"/train_config.yaml "$out/$name/" 2>/dev/null
  echo "$name: Warp modules $(grep -ac '^Module .*(cached)' "$out/$name/train.log") cached, $(grep -ac '^Module .*(compiled)' "$out/$name/train.log") compiled"
  sed -i '/^Module .*(cached)\|linesearch\|To disable the print/d' "$out/$name/train.log"
  tar -C "$out" -czf "$out/$name.tgz" "$name" && rm -rf "${out:?}/$name"
done
exit $status
