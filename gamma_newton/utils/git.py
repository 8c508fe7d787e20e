"""The repository commit, for results that must say which code produced them."""

from __future__ import annotations

import subprocess
from pathlib import Path

__all__ = ["commit_id"]


def commit_id() -> str:
    """Short commit of the working tree (``+dirty`` when files differ from it), or ``unknown``
    outside a git checkout (a copied tree, as on the GPU machine, reads ``commit.txt`` if present)."""
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "rev-parse", "--short=9", "HEAD"], cwd=root, capture_output=True, text=True,
                             check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True,
                               text=True, timeout=10).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        marker = root / "commit.txt"
        return marker.read_text().strip()[:9] if marker.is_file() else "unknown"
