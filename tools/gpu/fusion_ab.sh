#!/usr/bin/env bash
# The fusion bench of this tree (with its cluster-stage timings) and of one or more candidates on
# the same card, the base again (the spread of the two base runs is the noise), and the fusion tests
# on CUDA of every candidate (FUSION_AB_TEST_BASE=1: of the tree too; FUSION_AB_TEST_CANDIDATES=0:
# not of the candidates, for variants of the tree, or a space-separated list of the overlays' names
# to test only those; the bench tool's test runs on the CPU whatever the device, so it is left out),
# in the order below. Run after .gpu/install.sh.
#   bash tools/gpu/fusion_ab.sh OVERLAY_DIR [OVERLAY_DIR ...]
# An OVERLAY_DIR holds a candidate's files at their repository paths, in a folder under .gpu/ (git
# ignores it), carried with the call. The candidate is often an older commit's files, to time a
# change that has landed:
#   mkdir -p .gpu/overlay/gamma_newton/perception
#   for f in fusion.py fusion_kernels.py; do git show COMMIT:gamma_newton/perception/$f > .gpu/overlay/gamma_newton/perception/$f; done
# or a branch's changed files:
#   git worktree add /tmp/cand fusion-speed
#   (cd /tmp/cand && git diff --name-only main...HEAD | tar -cf - -T -) | (mkdir -p .gpu/overlay && tar -C .gpu/overlay -xf -)
# Order, most wanted first: the tree's bench, the first candidate's, the tree's tests
# (FUSION_AB_TEST_BASE=1), the other candidates' benches, the tree's bench again, the candidates'
# tests. FUSION_AB_DEADLINE (seconds since the epoch) skips what cannot finish before it (a bench
# needs 60 s, a test run 90 s): set it from the call's limit, e.g.
# FUSION_AB_DEADLINE=$(( $(date +%s) + 300 )), so that a call cut short still brings back the runs
# that finished. Prints one line per bench run and per test run; $OUT/fusion_ab.tgz holds every log
# and JSON folder, and is rewritten after every run (one archive: the device tool brings back only a
# few files per call, and what a killed call leaves under $OUT still comes back).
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
deadline=${FUSION_AB_DEADLINE:-0}
# Seconds left before the deadline (as good as unlimited without one).
seconds_left() { if [ "$deadline" -eq 0 ]; then echo 1000000; else echo $(( deadline - $(date +%s) )); fi; }
time_for() { [ "$(seconds_left)" -ge "$1" ]; }
# A run's timeout: its own limit, or what is left before the deadline if that is less.
budget() { local left=$(( $(seconds_left) - 5 )); echo $(( left < $1 ? left : $1 )); }
pack() { tar -C "$(dirname "$out")" -czf "$out.tgz.part" fusion_ab && mv "$out.tgz.part" "$out.tgz"; }
# The stage timings (profile=true) run after the timed inserts and cluster passes, so they leave
# those untouched.
bench_run() {
  local name=${trees[$1]} dir=${dirs[$1]}
  time_for 60 || { echo "$name: skipped (deadline)"; return; }
  (cd "$dir" && PYTHONPATH=/tmp/site:$dir timeout "$(budget 150)" python "${bench[@]}" profile=${FUSION_AB_PROFILE:-true} \
    out="$out/$name" hydra.run.dir="/tmp/fusion_ab_hydra/$name" > "$out/$name.log" 2>&1)
  sed -i '/^Module .*(cached)/d' "$out/$name.log"
  grep -a "^fusion on\|stages" "$out/$name.log" | sed "s/^/$name: /"
  pack
}
test_run() {
  local name=${trees[$1]} dir=${dirs[$1]}
  time_for 90 || { echo "tests ($name): skipped (deadline)"; return; }
  (cd "$dir" && PYTHONPATH=/tmp/site:$dir GAMMA_TEST_DEVICE=${FUSION_AB_TEST_DEVICE:-cuda:0} timeout "$(budget 200)" \
    python -m pytest -q -p no:cacheprovider tests/test_fusion.py -k "not bench_tool" > "$out/test_$name.log" 2>&1)
  sed -i '/^Module .*(cached)/d' "$out/test_$name.log"
  tail -1 "$out/test_$name.log" | sed "s/^/tests ($name): /"
  pack
}
last=$(( ${#trees[@]} - 1 ))
bench_run 0
[ "$last" -gt 1 ] && bench_run 1
[ "${FUSION_AB_TEST_BASE:-0}" = 1 ] && test_run 0
for (( i = 2; i < last; i++ )); do bench_run "$i"; done
bench_run "$last"
tested=${FUSION_AB_TEST_CANDIDATES:-1}
if [ "$tested" != 0 ]; then
  for (( i = 1; i < last; i++ )); do
    if [ "$tested" = 1 ] || [[ " $tested " == *" ${trees[$i]} "* ]]; then test_run "$i"; fi
  done
fi
pack && rm -rf "$out"
