#!/usr/bin/env bash
# Two xz packs of the GPU machine's missing packages instead of gpu-prep's wheel tarball, so that the
# fusion A/B needs 3 chunks and training 2 more, not 8 before anything runs.
#   bash tools/gpu/packs.sh make            # CPU machine, after gpu-prep + bundle.sh make + chunk_pieces.sh
#   bash tools/gpu/packs.sh stash           # GPU machine: keep this call's carried chunks (.gpu/pk*/)
#   bash tools/gpu/packs.sh install ab      # GPU: Warp (no CPU compiler), Hydra, OmegaConf, the kernel cache
#   bash tools/gpu/packs.sh install train   # GPU: Newton, MuJoCo, USD, rsl-rl and the rest (after ab)
# Why: gpu-prep's wheels are zip-deflated, 216 MiB in all; unpacked and xz-compressed they are 79 MiB
# (pack ab) + 39 MiB (pack train). Pack ab drops warp/bin/warp-clang.so (Warp's CPU compiler, which
# Warp loads only when present), warp/tests and warp/examples: the fusion bench and the CUDA fusion
# tests need none of them. Chunks are cut to fit one call beside the working tree (as chunk_pieces.sh),
# named .gpu/pkA0, .gpu/pkA1, ... and .gpu/pkT0, ...; .gpu/packs.sha256 holds each pack's checksum.
# Calls: one stash call per chunk but a pack's last (carry [".gpu/pkA0"]), then the install call
# carries the last chunk, .gpu/packs.sha256 and .gpu/bundle (the kernel cache).
# Environment (for tests): PACKS_CHUNK_MIB (chunk size; default: what fits beside the tree),
# PACKS_STASH (default /tmp/gpu-packs), PACKS_SITE (default /tmp/site).
set -euo pipefail
stash=${PACKS_STASH:-/tmp/gpu-packs}
site=${PACKS_SITE:-/tmp/site}
here=$(cd "$(dirname "$0")" && pwd)
case ${1:-} in
  make)
    [ -d .gpu/pc00 ] || { echo "no .gpu/pc00: run ../shared/hooks/gpu-prep, bundle.sh make, chunk_pieces.sh" >&2; exit 2; }
    tree_mib=$(bash "$(dirname "$0")/tree_mib.sh")
    chunk_mib=${PACKS_CHUNK_MIB:-$(( 62 - tree_mib ))}  # 2 MiB of headroom; a pack's last chunk rides with the bundle (3 MiB)
    [ "$chunk_mib" -ge 1 ] || { echo "the working tree is $tree_mib MiB: no room left for chunks" >&2; exit 2; }
    tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
    mkdir -p "$tmp/wheels" "$tmp/ab" "$tmp/train"
    cat .gpu/pc[0-9]*/piece.c* | tar -C "$tmp/wheels" -xf -
    for w in "$tmp"/wheels/*.whl; do
      case $(basename "$w") in
        warp_lang-*|hydra_core-*|omegaconf-*|antlr4_python3_runtime-*) dest=ab ;;  # what pack ab holds
        *) dest=train ;;
      esac
      unzip -q -o "$w" -d "$tmp/$dest"
    done
    # pip --target moves a wheel's .data/purelib into the site folder and drops its scripts; so do we.
    for d in "$tmp"/ab "$tmp"/train; do
      for data in "$d"/*.data; do
        [ -d "$data" ] || continue
        for sub in purelib platlib; do [ -d "$data/$sub" ] && cp -r "$data/$sub"/. "$d"/; done
        rm -rf "$data"
      done
    done
    rm -rf "$tmp"/ab/warp/bin/warp-clang.so "$tmp"/ab/warp/tests "$tmp"/ab/warp/examples
    cp -r .gpu/bundle/extra/. "$tmp/train/"  # GitPython's packages: rsl-rl imports git
    rm -rf .gpu/pk[AT][0-9]* .gpu/packs.sha256
    for pack in ab train; do
      letter=$([ $pack = ab ] && echo A || echo T)
      tar -C "$tmp/$pack" -cf - . | xz -T0 -6 | split -b "${chunk_mib}M" -d -a 1 - "$tmp/$pack.xz."
      for f in "$tmp/$pack".xz.*; do
        dir=.gpu/pk$letter${f##*.}; mkdir -p "$dir"; mv "$f" "$dir/"
      done
      echo "$(cat .gpu/pk$letter[0-9]*/$pack.xz.* | sha256sum | cut -c1-64) $pack" >> .gpu/packs.sha256
      echo "pack $pack: $(cat .gpu/pk$letter[0-9]*/$pack.xz.* | wc -c) bytes in $(ls -d .gpu/pk$letter[0-9]* | tr '\n' ' ')"
    done ;;
  stash)
    mkdir -p "$stash"
    cp .gpu/pk[AT][0-9]*/*.xz.* "$stash"/ 2>/dev/null || true
    echo "chunks stashed: $(ls "$stash" | tr '\n' ' ')" ;;
  install)
    pack=${2:?usage: packs.sh install ab|train}
    bash "$0" stash
    want=$(awk -v p="$pack" '$2 == p {print $1}' .gpu/packs.sha256)
    [ -n "$want" ] || { echo "no checksum for pack $pack in .gpu/packs.sha256: carry it" >&2; exit 3; }
    got=$(cat "$stash/$pack".xz.* | sha256sum | cut -c1-64)
    [ "$got" = "$want" ] || { echo "pack $pack: chunks missing or stale ($(ls "$stash" | tr '\n' ' ')): carry the rest" >&2; exit 3; }
    mkdir -p "$site"
    # Python's lzma, not xz(1): the image is not known to have xz-utils.
    cat "$stash/$pack".xz.* | python3 -c 'import sys, tarfile; tarfile.open(fileobj=sys.stdin.buffer, mode="r|xz").extractall(sys.argv[1], filter="fully_trusted")' "$site"
    if [ "$pack" = ab ]; then
      bash "$here/kernel_cache.sh" unpack .gpu/bundle/warpcache.tgz "$site"
      nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no nvidia-smi"
      # The device's .git can lag the carried working tree (it showed the HEAD at the session's start).
      echo "git HEAD here: $(git log -1 --format=%h 2>/dev/null || echo none)"
      date -u
    fi
    echo "pack $pack installed into $site; use: export PYTHONPATH=$site:\$PWD" ;;
  *) echo "usage: packs.sh make | stash | install ab|train" >&2; exit 2 ;;
esac
