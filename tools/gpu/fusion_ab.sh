#!/usr/bin/env bash
# The fusion bench of this tree (with its cluster-stage timings) and of one or more candidates, one
# after the other on the same card, then the base again (the spread of the two base runs is the
# noise), then the fusion tests on CUDA of every candidate (FUSION_AB_TEST_BASE=1: of the tree too;
# FUSION_AB_TEST_CANDIDATES=0: not of the candidates, for variants of the tree; the bench tool's test
# runs on the CPU whatever the device, so it is left out). Run after .gpu/install.sh.
#   bash tools/gpu/fusion_ab.sh OVERLAY_DIR [OVERLAY_DIR ...]
# An OVERLAY_DIR holds a candidate's files at their repository paths, in a folder under .gpu/ (git
# ignores it), carried with the call. The candidate is often an older commit's files, to time a
# change that has landed:
#   mkdir -p .gpu/overlay/gamma_newton/perception
#   for f in fusion.py fusion_kernels.py; do git show COMMIT:gamma_newton/perception/$f > .gpu/overlay/gamma_newton/perception/$f; done
# or a branch's changed files:
#   git worktree add /tmp/cand fusion-speed
#   (cd /tmp/cand && git diff --name-only main...HEAD | tar -cf - -T -) | (mkdir -p .gpu/overlay && tar -C .gpu/overlay -xf -)
# Prints one line per bench run and per test run; $OUT/fusion_ab.tgz holds every log and JSON
# folder (one archive: the device tool brings back only a few files per call).
# FUSION_AB_PROFILE=false leaves out the stage timings (for an overlay older than them).
# FUSION_AB_ARGS and FUSION_AB_TEST_DEVICE replace the bench's arguments and the tests' device (a
# dry run on the CPU machine: FUSION_AB_ARGS="num_envs=64 grasps_per_env=16 steps=3 device=cpu"
# FUSION_AB_TEST_DEVICE=cpu).
set -uo pipefail
out=${OUT:-/tmp/out}/fusion_ab
export PYTHONUNBUFFERED=1
mkdir -p "$out"
read -r -a args <<< "${FUSION_AB_ARGS:-num_envs=4096 grasps_per_env=64 device=cuda}"
bench=(tools/bench_fusion.py "${args[@]}")
trees=(base); dirs=("$PWD")
for overlay in "$@"; do
  name=$(basename "$overlay"); tree=/tmp/fusion_ab_$name
  rm -rf "$tree" && mkdir -p "$tree"
  tar --exclude=./outputs --exclude=./.gpu -cf - . | tar -C "$tree" -xf - && cp -r "$(realpath "$overlay")/." "$tree/"
  trees+=("$name"); dirs+=("$tree")
done
trees+=(base_again); dirs+=("$PWD")
# The stage timings (profile=true) run after the timed inserts and cluster passes, so they leave
# those untouched.
for i in "${!trees[@]}"; do
  name=${trees[$i]}
  (cd "${dirs[$i]}" && PYTHONPATH=/tmp/site:${dirs[$i]} timeout 150 python "${bench[@]}" profile=${FUSION_AB_PROFILE:-true} \
    out="$out/$name" hydra.run.dir="/tmp/fusion_ab_hydra/$name" > "$out/$name.log" 2>&1)
  grep -a "^fusion on\|stages" "$out/$name.log" | sed "s/^/$name: /"
done
for i in "${!trees[@]}"; do
  name=${trees[$i]}; [ "$name" = base_again ] && continue
  [ "$name" = base ] && [ "${FUSION_AB_TEST_BASE:-0}" != 1 ] && continue
  [ "$name" != base ] && [ "${FUSION_AB_TEST_CANDIDATES:-1}" = 0 ] && continue
  (cd "${dirs[$i]}" && PYTHONPATH=/tmp/site:${dirs[$i]} GAMMA_TEST_DEVICE=${FUSION_AB_TEST_DEVICE:-cuda:0} timeout 200 \
    python -m pytest -q -p no:cacheprovider tests/test_fusion.py -k "not bench_tool" > "$out/test_$name.log" 2>&1)
  tail -1 "$out/test_$name.log" | sed "s/^/tests ($name): /"
done
sed -i '/^Module .*(cached)/d' "$out"/*.log
tar -C "$(dirname "$out")" -czf "$out.tgz" fusion_ab && rm -rf "$out"
