#!/usr/bin/env bash
# Warp's CUDA kernel cache across fresh GPU machines (see tools/gpu/precompile_kernels.py).
#   bash tools/gpu/kernel_cache.sh unpack ARCHIVE.tgz SITE_DIR  # into Warp's cache, before the first build;
#                                                             # SITE_DIR/sitecustomize.py makes Warp use CUBIN
#   bash tools/gpu/kernel_cache.sh pack OUT.tgz                 # this machine's compiled binaries, for the next session
#   bash tools/gpu/kernel_cache.sh pack-dir CACHE_DIR OUT.tgz   # a folder made by precompile_kernels.py
#   bash tools/gpu/kernel_cache.sh count                        # module variants in the cache
# An archive holds "warpcache/<version>/<module id>/<module id>.sm90.cubin" and its .meta; the .cu
# sources and build folders stay behind (Warp needs only the binary and its .meta to skip a compile).
set -euo pipefail
cache=${WARP_CACHE_PATH:-$HOME/.cache/warp}
pack() {
  local target; target=$(realpath -m "$2")
  (cd "$1" && find . \( -name '*.cubin' -o -name '*.meta' \) -not -path '*_p[0-9]*_t[0-9]*/*' \
    | tar -czf "$target" --transform 's,^\./,warpcache/,' -T -)
  echo "kernel cache: packed $(tar -tzf "$2" | grep -c '\.cubin$') binaries into $2 ($(du -h "$2" | cut -f1))"
}
case ${1:-} in
  unpack)
    mkdir -p "$cache" "$3"
    before=$(find "$cache" -name '*.cubin' 2>/dev/null | wc -l)
    tar -C "$cache" -xzf "$2" --strip-components=1
    # The driver is newer than Warp's CUDA toolkit, so Warp would compile (and look for) PTX.
    echo 'import warp; warp.config.cuda_output = "cubin"' > "$3/sitecustomize.py"
    echo "kernel cache: $(( $(find "$cache" -name '*.cubin' | wc -l) - before )) binaries added to $cache; CUBIN output on" ;;
  pack) pack "$cache" "$2" ;;
  pack-dir) pack "$2" "$3" ;;
  count) echo "$(find "$cache" -name '*.cubin' | wc -l) CUBIN and $(find "$cache" -name '*.ptx' | wc -l) PTX module binaries in $cache" ;;
  *) echo "usage: kernel_cache.sh unpack ARCHIVE.tgz SITE_DIR | pack OUT.tgz | pack-dir DIR OUT.tgz | count" >&2; exit 2 ;;
esac
