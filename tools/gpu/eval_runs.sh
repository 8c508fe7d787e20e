#!/usr/bin/env bash
# Evaluate the latest checkpoint of each named run (outputs/gpu_runs/NAME, see train_runs.sh, else the
# committed checkpoints/${ROBOT:-b1z1}/NAME), and
# optionally the scripted oracle, on both b1z1 episode sets, side by side on one GPU.
#   bash tools/gpu/eval_runs.sh TIMEOUT_S NUM_EPISODES NAME[@SET][:N] [NAME[@SET][:N] ...] [oracle[@SET][:N]]
# NAME@SET plays one set only (non_cluttered or cluttered); NAME:N plays the first N episodes instead
# of NUM_EPISODES (a slow method beside quick ones). Play stops TIMEOUT_S - 75 s (at least
# 30 s) after the build (eval.max_wall_s) and writes the episodes that finished (complete: false); the timeout only
# backs that up.
# On the GPU every episode gets a world of its own (eval.one_world_per_episode's default on CUDA).
# $OUT/eval.tgz holds eval/NAME/eval_*.json / eval_*.md, one log per job and the card's memory use
# every 15 s (one archive: the device tool brings back only a few files per call).
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
out=${OUT:-/tmp/out}
limit=$1; episodes=$2; shift 2
mkdir -p "$out/eval"
nvidia-smi --query-gpu=timestamp,memory.used,utilization.gpu --format=csv -l 15 > "$out/eval/gpu_mem.csv" 2>/dev/null &
smi=$!
latest() { ls "$1"/model_*.pt 2>/dev/null | sed 's/.*model_\([0-9]*\)\.pt/\1 &/' | sort -n | tail -1 | cut -d' ' -f2; }
pids=()
for spec in "$@"; do
  count=$episodes
  if [[ $spec == *:* ]]; then count=${spec##*:}; spec=${spec%:*}; fi
  name=${spec%@*}; sets=(non_cluttered cluttered)
  [ "$spec" != "$name" ] && sets=("${spec#*@}")
  # The run's latest checkpoint on this machine, else its committed one (checkpoints/<robot>/NAME).
  ckpt=$(latest outputs/gpu_runs/$name); [ -z "$ckpt" ] && ckpt=$(latest checkpoints/${ROBOT:-b1z1}/$name)
  if [ "$name" = oracle ]; then source=(policy=oracle); else source=("checkpoint=$ckpt"); fi
  for set in "${sets[@]}"; do
    timeout "$limit" python tools/eval.py "${source[@]}" episodes=$set eval.num_episodes="$count" eval.max_wall_s=$(( limit > 105 ? limit - 75 : 30 )) \
      eval.out="$out/eval/$name" hydra.run.dir="outputs/gpu_runs/eval_hydra/${name}_$set" \
      > "$out/eval/${name}_$set.log" 2>&1 &
    pids+=($!)
    sleep 3
  done
done
for pid in "${pids[@]}"; do wait "$pid"; done
kill "$smi" 2>/dev/null
for f in "$out"/eval/*.log; do sed -i '/^Module .*(cached)\|linesearch\|To disable the print/d' "$f"; done
cat "$out"/eval/*/*.md 2>/dev/null
grep -a -l "Error" "$out"/eval/*.log 2>/dev/null | while read -r f; do echo "== $f"; grep -a "Error" "$f" | tail -3; done
tar -C "$out" -czf "$out/eval.tgz" eval && rm -rf "${out:?}/eval"
