#!/usr/bin/env bash
# The fusion bench of this tree (with its cluster-stage timings) and of a candidate, one after the
# other on the same card, then this tree's fusion tests on CUDA. Run after .gpu/install.sh.
#   bash tools/gpu/fusion_ab.sh OVERLAY_DIR
# OVERLAY_DIR holds the candidate's files at their repository paths, in a folder under .gpu/ (git
# ignores it), carried with the call. The candidate is often an older commit's files, to time a
# change that has landed:
#   mkdir -p .gpu/overlay/gamma_newton/perception
#   for f in fusion.py fusion_kernels.py; do git show COMMIT:gamma_newton/perception/$f > .gpu/overlay/gamma_newton/perception/$f; done
# or a branch's changed files:
#   git worktree add /tmp/cand fusion-speed
#   (cd /tmp/cand && git diff --name-only main...HEAD | tar -cf - -T -) | (mkdir -p .gpu/overlay && tar -C .gpu/overlay -xf -)
# Writes $OUT/{base,candidate}.log with their JSON folders and $OUT/test_fusion_cuda.log.
# FUSION_AB_ARGS and FUSION_AB_TEST_DEVICE replace the bench's arguments and the tests' device (a
# dry run on the CPU machine: FUSION_AB_ARGS="num_envs=64 grasps_per_env=16 steps=3 device=cpu"
# FUSION_AB_TEST_DEVICE=cpu).
set -uo pipefail
overlay=$(realpath "$1")
out=${OUT:-/tmp/out}
export PYTHONUNBUFFERED=1
mkdir -p "$out"
read -r -a args <<< "${FUSION_AB_ARGS:-num_envs=4096 grasps_per_env=64 device=cuda}"
bench=(tools/bench_fusion.py "${args[@]}")
# The stage timings (profile=true) run after the timed inserts and cluster passes, so they leave
# those untouched; only the tree's code is known to have them (an overlay may be older).
PYTHONPATH=/tmp/site:$PWD timeout 150 python "${bench[@]}" profile=true out="$out/base" hydra.run.dir=/tmp/fusion_ab_base \
  > "$out/base.log" 2>&1
grep -a "^fusion on\|stages" "$out/base.log" | sed 's/^/base: /'
cand=/tmp/fusion_ab_candidate
rm -rf "$cand" && mkdir -p "$cand"
tar --exclude=./outputs --exclude=./.gpu -cf - . | tar -C "$cand" -xf - && cp -r "$overlay/." "$cand/"
(cd "$cand" && PYTHONPATH=/tmp/site:$cand timeout 150 python "${bench[@]}" out="$out/candidate" \
  hydra.run.dir=/tmp/fusion_ab_cand > "$out/candidate.log" 2>&1)
grep -a "^fusion on" "$out/candidate.log" | sed 's/^/candidate: /'
PYTHONPATH=/tmp/site:$PWD GAMMA_TEST_DEVICE=${FUSION_AB_TEST_DEVICE:-cuda:0} timeout 200 python -m pytest -q -p no:cacheprovider \
  tests/test_fusion.py > "$out/test_fusion_cuda.log" 2>&1
tail -2 "$out/test_fusion_cuda.log" | sed 's/^/tests (this tree): /'
sed -i '/^Module .*(cached)/d' "$out"/*.log
