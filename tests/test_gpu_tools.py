"""The GPU-session shell tools that can run on this machine: the wheel chunks of tools/gpu/chunk_pieces.sh
and the xz packs of tools/gpu/packs.sh."""

from __future__ import annotations

import hashlib
import io
import re
import shutil
import subprocess
import tarfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CHUNK_PIECES = REPO / "tools" / "gpu" / "chunk_pieces.sh"
PACKS = REPO / "tools" / "gpu" / "packs.sh"

pytestmark = pytest.mark.skipif(shutil.which("git") is None or shutil.which("bash") is None,
                                reason="needs git and bash")


def _tar(files: dict[str, bytes], mode: str = "w") -> bytes:
    """A tar stream (``mode`` "w") or gzipped archive ("w:gz") of ``files``, name -> contents."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode=mode) as tar:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return buffer.getvalue()


def _wheel_tar(num_files: int, size: int, seed: int) -> bytes:
    """A tar stream of ``num_files`` incompressible files of ``size`` bytes, like gpu-prep's."""
    rng = np.random.default_rng(seed)
    return _tar({f"./wheel_{i}-1.0-py3-none-any.whl": rng.integers(0, 256, size, dtype=np.uint8).tobytes()
                 for i in range(num_files)})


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


def _wheel(files: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as wheel:
        for name, data in files.items():
            wheel.writestr(name, data)
    return buffer.getvalue()


@pytest.mark.skipif(shutil.which("xz") is None or shutil.which("unzip") is None, reason="packs.sh make needs xz and unzip")
def test_packs_split_the_wheels_in_two_and_install_only_when_every_chunk_is_there(tmp_path):
    repo = tmp_path / "repo"
    (repo / ".gpu" / "pc00").mkdir(parents=True)
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    (repo / ".gitignore").write_text(".gpu/\n")
    warp_so = np.random.default_rng(3).integers(0, 256, 5 << 19, dtype=np.uint8).tobytes()  # 2.5 MiB, incompressible
    wheels = {
        "./warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl": _wheel({
            "warp/__init__.py": b"VERSION = 1\n", "warp/bin/warp.so": warp_so, "warp/bin/warp-clang.so": b"clang",
            "warp/tests/test_a.py": b"", "warp/examples/a.py": b""}),
        "./hydra_core-1.3.8-py3-none-any.whl": _wheel({"hydra/__init__.py": b""}),
        "./antlr4_python3_runtime-4.9.3-py3-none-any.whl": _wheel({
            "antlr4/__init__.py": b"", "antlr4_python3_runtime-4.9.3.data/scripts/pygrun": b"#!",
            "antlr4_python3_runtime-4.9.3.data/purelib/antlr_extra.py": b""}),
        "./newton-1.8.0-py3-none-any.whl": _wheel({"newton/__init__.py": b""}),
    }
    (repo / ".gpu" / "pc00" / "piece.c00").write_bytes(_tar(wheels))
    (repo / ".gpu" / "bundle" / "extra" / "git").mkdir(parents=True)
    (repo / ".gpu" / "bundle" / "extra" / "git" / "__init__.py").write_text("")
    (repo / ".gpu" / "bundle" / "warpcache.tgz").write_bytes(
        _tar({"warpcache/1.19.0/m/m.sm90.cubin": b"cubin", "warpcache/1.19.0/m/m.meta": b"{}"}, mode="w:gz"))
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "PACKS_CHUNK_MIB": "1",
           "PACKS_STASH": str(tmp_path / "stash"), "PACKS_SITE": str(tmp_path / "site"),
           "WARP_CACHE_PATH": str(tmp_path / "cache")}
    env["PATH"] = f"{Path(shutil.which('python3')).parent}:{env['PATH']}"

    def packs(*args):
        return subprocess.run(["bash", str(PACKS), *args], cwd=repo, capture_output=True, text=True, env=env)

    made = packs("make")
    assert made.returncode == 0, made.stderr
    ab_chunks = sorted(p.name for p in (repo / ".gpu").glob("pkA*"))
    assert ab_chunks == ["pkA0", "pkA1", "pkA2"]  # 2.5 MiB of Warp in chunks of 1 MiB
    assert [p.name for p in (repo / ".gpu").glob("pkT*")] == ["pkT0"]
    sums = dict(line.split()[::-1] for line in (repo / ".gpu" / "packs.sha256").read_text().splitlines())
    assert set(sums) == {"ab", "train"}

    # A call that carries only two of pack ab's three chunks: the install stops and names the problem.
    shutil.move(repo / ".gpu" / "pkA2", tmp_path / "pkA2")
    missing = packs("install", "ab")
    assert missing.returncode == 3 and "chunks missing or stale" in missing.stderr
    assert not (tmp_path / "site" / "warp").exists()
    shutil.move(tmp_path / "pkA2", repo / ".gpu" / "pkA2")
    installed = packs("install", "ab")
    assert installed.returncode == 0, installed.stderr
    site = tmp_path / "site"
    assert (site / "warp" / "bin" / "warp.so").read_bytes() == warp_so
    assert not (site / "warp" / "bin" / "warp-clang.so").exists()
    assert not (site / "warp" / "tests").exists() and not (site / "warp" / "examples").exists()
    assert (site / "hydra" / "__init__.py").exists() and (site / "antlr_extra.py").exists()
    assert not list(site.glob("*.data")) and not (site / "newton").exists()
    assert (site / "sitecustomize.py").exists() and (tmp_path / "cache" / "1.19.0" / "m" / "m.sm90.cubin").exists()

    trained = packs("install", "train")
    assert trained.returncode == 0, trained.stderr
    assert (site / "newton" / "__init__.py").exists() and (site / "git" / "__init__.py").exists()
