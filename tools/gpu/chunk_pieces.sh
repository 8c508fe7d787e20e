#!/usr/bin/env bash
# Re-cut ../shared/hooks/gpu-prep's wheel pieces (.gpu/p1 .. .gpu/pN, sized by gpu-prep) into chunks
# that each fit one device call beside the working tree, and set .gpu/install.sh's count to match.
#   ../shared/hooks/gpu-prep && bash tools/gpu/bundle.sh make && bash tools/gpu/chunk_pieces.sh
# Why: a call carries the working tree (tracked and untracked-not-ignored files) plus its carried
# paths, 64 MiB at most. With the three committed checkpoints the tree is 34 MiB, so a 32 MB piece
# no longer fits beside it ("the working tree is larger than 64 MiB").
# Then: one stash call per chunk, back to back (carry [".gpu/pcNN", ".gpu/stash.sh"], command
# `bash .gpu/stash.sh`), and the install call carries no chunk, only [".gpu/stash.sh",
# ".gpu/install.sh", ".gpu/bundle"] and any overlay, so that it fits whatever the last chunk's size.
# The chunks are cut from the pieces' concatenation in piece order (p1, p2, ..., p10), and
# install.sh's checksum is recomputed from the chunks: gpu-prep sums `cat .gpu/p*/piece.*`, whose
# glob order (p1, p10, p2, ...) is not the tar stream's once there are ten pieces or more, so its
# own sum would never match on the device.
set -euo pipefail
[ -f .gpu/install.sh ] || { echo "no .gpu/install.sh: run ../shared/hooks/gpu-prep first" >&2; exit 2; }
pieces=$(ls -d .gpu/p[0-9]* 2>/dev/null | sort -V)
[ -n "$pieces" ] || { echo "no .gpu/p1 .. pN: run ../shared/hooks/gpu-prep first" >&2; exit 2; }
tree_mib=$(bash "$(dirname "$0")/tree_mib.sh")
chunk_mib=$(( 62 - tree_mib ))  # 2 MiB of headroom under the limit
[ "$chunk_mib" -ge 4 ] || { echo "the working tree is $tree_mib MiB: no room left for wheel chunks" >&2; exit 2; }
rm -rf .gpu/pc[0-9]*
tmp=$(mktemp -d)
for d in $pieces; do cat "$d"/piece.*; done | split -b "${chunk_mib}M" -d -a 2 - "$tmp/piece.c"
count=0
for f in "$tmp"/piece.c*; do
  dir=.gpu/pc${f##*.c}; mkdir -p "$dir"; mv "$f" "$dir/"; count=$((count + 1))
done
rmdir "$tmp"
tar -tf <(cat .gpu/pc[0-9]*/piece.c*) > /dev/null || { echo "the chunks do not make a valid tar stream" >&2; exit 3; }
sum=$(cat .gpu/pc[0-9]*/piece.c* | sha256sum | cut -c1-64)
sed -i "s/\"[0-9a-f]\{64\}\"/\"$sum\"/" .gpu/install.sh
grep -q "\"$sum\"" .gpu/install.sh || { echo "could not set the checksum in .gpu/install.sh" >&2; exit 3; }
sed -i "s/\[ \"\$n\" -eq [0-9]* \]/[ \"\$n\" -eq $count ]/; s/only \$n of [0-9]* pieces/only \$n of $count pieces/" .gpu/install.sh
sed -i "s/of [0-9]*\( (chunks)\)\?\"\$/of $count (chunks)\"/" .gpu/stash.sh
grep -q "\"\$n\" -eq $count \]" .gpu/install.sh || { echo "could not set the chunk count in .gpu/install.sh" >&2; exit 3; }
echo "working tree $tree_mib MiB: $count chunks of at most $chunk_mib MiB: $(ls -d .gpu/pc[0-9]* | tr '\n' ' ')"
