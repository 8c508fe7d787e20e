#!/usr/bin/env bash
# What a fresh GPU machine needs beside ../shared/hooks/gpu-prep's wheel pieces, in one folder.
#   bash tools/gpu/bundle.sh make [DIR]     # CPU machine, after gpu-prep (which clears .gpu/); DIR: .gpu/bundle
#   bash tools/gpu/bundle.sh install [DIR]  # GPU machine, in the call that carries the last piece and DIR
# make: GitPython's packages (git, gitdb, smmap: rsl-rl imports them, gpu-prep does not pack them)
# copied from this machine's site-packages, and Warp's CUDA kernel cache built on the CPU
# (tools/gpu/precompile_kernels.py, 30 s to 5 min) and packed (tools/gpu/kernel_cache.sh).
# install: .gpu/install.sh (all pieces into /tmp/site), the extra packages, the kernel cache;
# prints the card and the commit. Then: export PYTHONPATH=/tmp/site:$PWD.
# The pieces no longer fit a call beside the working tree: after make, cut them into chunks that do
# (bash tools/gpu/chunk_pieces.sh), stash every chunk, then carry DIR in the install call, e.g.
#   run carry=[".gpu/stash.sh", ".gpu/install.sh", ".gpu/bundle"]
#       command='bash tools/gpu/bundle.sh install && export PYTHONPATH=/tmp/site:$PWD && ...'
# A session's calls are: the stash calls, then this install with the first work in the same call
# (a machine idle for ~30 s is given back and everything on it is lost).
set -euo pipefail
dir=${2:-.gpu/bundle}
case ${1:-} in
  make)
    [ -d .gpu ] || { echo "no .gpu/: run ../shared/hooks/gpu-prep first (it clears .gpu/)" >&2; exit 2; }
    site=$(python -c "import site; print(site.getsitepackages()[0])")
    mkdir -p "$dir/extra"
    cp -r "$site/git" "$site/gitdb" "$site/smmap" "$dir/extra/"
    rm -rf /tmp/warpcache
    python tools/gpu/precompile_kernels.py out=/tmp/warpcache 2>&1 | grep -v '^Module' | tail -3
    bash tools/gpu/kernel_cache.sh pack-dir /tmp/warpcache "$dir/warpcache.tgz"
    echo "bundle: $(du -sh "$dir" | cut -f1) in $dir" ;;
  install)
    log=${OUT:-/tmp}/install.log
    bash .gpu/install.sh > "$log" 2>&1 || { tail -5 "$log"; exit 3; }
    tail -1 "$log"
    cp -r "$dir"/extra/* /tmp/site/
    bash tools/gpu/kernel_cache.sh unpack "$dir/warpcache.tgz" /tmp/site
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
    git log -1 --format=%H 2>/dev/null || true
    date -u ;;
  *) echo "usage: bundle.sh make [DIR] | install [DIR]" >&2; exit 2 ;;
esac
