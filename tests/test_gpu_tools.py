"""The GPU-session shell tools that can run on this machine: the wheel chunks of tools/gpu/chunk_pieces.sh."""

from __future__ import annotations

import hashlib
import io
import re
import shutil
import subprocess
import tarfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CHUNK_PIECES = REPO / "tools" / "gpu" / "chunk_pieces.sh"

pytestmark = pytest.mark.skipif(shutil.which("git") is None or shutil.which("bash") is None,
                                reason="needs git and bash")


def _wheel_tar(num_files: int, size: int, seed: int) -> bytes:
    """A tar stream of ``num_files`` incompressible files of ``size`` bytes, like gpu-prep's."""
    rng = np.random.default_rng(seed)
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        for i in range(num_files):
            data = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
            info = tarfile.TarInfo(f"./wheel_{i}-1.0-py3-none-any.whl")
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return buffer.getvalue()


def _fake_gpu_prep(repo: Path, stream: bytes, num_pieces: int) -> None:
    """Lay out .gpu/ as ../shared/hooks/gpu-prep does: p1 .. pN each holding piece.NN, and an
    install.sh whose checksum is of `cat .gpu/p*/piece.*` in glob order (p1, p10, p2, ...)."""
    piece_size = -(-len(stream) // num_pieces)
    pieces = [stream[i:i + piece_size] for i in range(0, len(stream), piece_size)]
    assert len(pieces) == num_pieces
    for i, piece in enumerate(pieces):
        folder = repo / ".gpu" / f"p{i + 1}"
        folder.mkdir(parents=True)
        (folder / f"piece.{i:02d}").write_bytes(piece)
    glob_order = sorted((repo / ".gpu").glob("p*/piece.*"), key=lambda p: str(p))
    glob_sum = hashlib.sha256(b"".join(p.read_bytes() for p in glob_order)).hexdigest()
    (repo / ".gpu" / "install.sh").write_text(
        "#!/usr/bin/env bash\n"
        "bash .gpu/stash.sh\n"
        "n=$(ls /tmp/gpu-pieces | wc -l)\n"
        f'[ "$n" -eq {num_pieces} ] || {{ echo "only $n of {num_pieces} pieces on this machine"; exit 3; }}\n'
        f'[ "$(cat /tmp/gpu-pieces/piece.* | sha256sum | cut -c1-64)" = "{glob_sum}" ] || exit 3\n')
    (repo / ".gpu" / "stash.sh").write_text(
        "#!/usr/bin/env bash\nmkdir -p /tmp/gpu-pieces && cp .gpu/p*/piece.* /tmp/gpu-pieces/ 2>/dev/null\n"
        f'echo "pieces stashed: $(ls /tmp/gpu-pieces | wc -l) of {num_pieces}"\n')


def test_chunks_rebuild_the_wheel_stream_with_ten_pieces_and_install_checks_their_sum(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    # A 40 MiB working tree leaves 62 - 41 = 21 MiB per chunk, so a 50 MiB stream makes 3 chunks.
    (repo / "big.bin").write_bytes(np.random.default_rng(1).integers(0, 256, 40 << 20, dtype=np.uint8).tobytes())
    (repo / ".gitignore").write_text(".gpu/\n")
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    subprocess.run(["git", "add", "."], cwd=repo, check=True)  # chunk_pieces sizes the tree by git ls-files
    stream = _wheel_tar(num_files=5, size=10 << 20, seed=0)
    _fake_gpu_prep(repo, stream, num_pieces=10)

    result = subprocess.run(["bash", str(CHUNK_PIECES)], cwd=repo, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "3 chunks of at most 21 MiB" in result.stdout

    chunks = sorted((repo / ".gpu").glob("pc*/piece.c*"), key=lambda p: p.name)
    assert [c.parent.name for c in chunks] == ["pc00", "pc01", "pc02"]
    assert all(c.stat().st_size <= 21 << 20 for c in chunks)
    joined = b"".join(c.read_bytes() for c in chunks)
    assert joined == stream  # the pieces in p1, p2, ..., p10 order, not glob order
    install = (repo / ".gpu" / "install.sh").read_text()
    assert re.findall(r'"([0-9a-f]{64})"', install) == [hashlib.sha256(stream).hexdigest()]
    assert '[ "$n" -eq 3 ]' in install and "only $n of 3 pieces" in install
    assert "of 3 (chunks)" in (repo / ".gpu" / "stash.sh").read_text()


def test_chunk_pieces_refuses_a_stream_that_is_not_a_tar(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    (repo / ".gitignore").write_text(".gpu/\n")
    _fake_gpu_prep(repo, np.random.default_rng(2).integers(0, 256, 3 << 20, dtype=np.uint8).tobytes(), num_pieces=3)
    result = subprocess.run(["bash", str(CHUNK_PIECES)], cwd=repo, capture_output=True, text=True)
    assert result.returncode != 0
    assert "do not make a valid tar stream" in result.stderr
