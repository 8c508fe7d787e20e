#!/usr/bin/env bash
# Warp's CUDA kernel cache across fresh GPU machines (see tools/gpu/precompile_kernels.py).
#   bash tools/gpu/kernel_cache.sh unpack ARCHIVE.tgz   # into Warp's default cache, before the first build
#   bash tools/gpu/kernel_cache.sh pack OUT.tgz         # this machine's compiled binaries, for the next session
#   bash tools/gpu/kernel_cache.sh count                # modules in the cache
# An archive holds "<version>/<module id>/<module id>.{sm90.cubin,sm75.ptx,*.meta}"; the .cu sources
# and build folders stay behind (Warp needs only the binary and its .meta to skip a compile).
set -euo pipefail
cache=${WARP_CACHE_PATH:-$HOME/.cache/warp}
case ${1:-} in
  unpack)
    mkdir -p "$cache"
    before=$(find "$cache" -name '*.meta' 2>/dev/null | wc -l)
    tar -C "$cache" -xzf "$2" --strip-components=1
    echo "kernel cache: $(( $(find "$cache" -name '*.meta' | wc -l) - before )) module variants added to $cache" ;;
  pack)
    (cd "$cache" && find . -name '*.cubin' -o -name '*.ptx' -o -name '*.meta' | grep -v '_p[0-9]*_t[0-9]*/' \
      | tar -czf "$2" --transform 's,^\./,warpcache/,' -T -)
    echo "kernel cache: packed $(tar -tzf "$2" | grep -c '\.meta$') module variants into $2 ($(du -h "$2" | cut -f1))" ;;
  count)
    echo "$(find "$cache" -name '*.meta' | wc -l) module variants in $cache" ;;
  *) echo "usage: kernel_cache.sh unpack ARCHIVE.tgz | pack OUT.tgz | count" >&2; exit 2 ;;
esac
