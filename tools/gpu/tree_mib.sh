#!/usr/bin/env bash
# MiB (rounded up) of what a device call carries as the working tree: tracked files and untracked
# ones git does not ignore. chunk_pieces.sh and packs.sh size their chunks to fit beside it (64 MiB a call).
set -euo pipefail
git ls-files -z --cached --others --exclude-standard | xargs -0 stat -c %s | awk '{s += $1} END {print int(s / 1048576) + 1}'
