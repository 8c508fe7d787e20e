"""tools/precompile_kernels.py writes where Warp reads: WARP_CACHE_PATH=DIR makes Warp read
DIR/<warp version>, so the binaries (and the archive's paths) must carry that folder."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tarfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("precompile_kernels", REPO / "tools" / "precompile_kernels.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cache_folder_is_the_one_warp_reads_under_warp_cache_path(tmp_path):
    import warp as wp

    env = dict(os.environ, WARP_CACHE_PATH=str(tmp_path))
    read = subprocess.run([sys.executable, "-c", "import warp as wp; wp.config.quiet = True; wp.init(); "
                           "print(wp.config.kernel_cache_dir)"],
                          env=env, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
    assert Path(read) == _tool().kernel_cache_dir(tmp_path, wp.config.version)
    assert Path(read) != tmp_path


def test_archive_unpacks_into_the_folder_warp_reads(tmp_path):
    tool = _tool()
    out = tmp_path / "out"
    cache = tool.kernel_cache_dir(out, "9.9.9")
    module = cache / "wp_kernels_abc1234"
    module.mkdir(parents=True)
    (module / "wp_kernels_abc1234.sm90.cubin").write_bytes(b"\x7fELF")
    (module / "wp_kernels_abc1234.meta").write_text("{}")
    (module / "wp_kernels_abc1234.cu").write_text("// source: stays behind")
    build = cache / "wp_kernels_abc1234_p12_t34"  # a per-process build folder: stays behind
    build.mkdir()
    (build / "wp_kernels_abc1234.sm90.cubin").write_bytes(b"\x7fELF")

    archive = tmp_path / "cache.tgz"
    assert tool.write_archive(out, cache, archive) == 2
    target = tmp_path / "node"
    with tarfile.open(archive) as tar:
        tar.extractall(target, filter="data")
    unpacked = sorted(p.relative_to(target).as_posix() for p in target.rglob("*") if p.is_file())
    assert unpacked == ["9.9.9/wp_kernels_abc1234/wp_kernels_abc1234.meta",
                        "9.9.9/wp_kernels_abc1234/wp_kernels_abc1234.sm90.cubin"]
    assert (tool.kernel_cache_dir(target, "9.9.9") / "wp_kernels_abc1234").is_dir()


def test_arguments_beside_the_tools_own_are_overrides_of_the_compiled_training_config():
    import pytest

    tool = _tool()
    opts, overrides = tool._options(["out=/tmp/wc", "robot=spot", "sim.render.order=pixel_priority", "arch=90"])
    assert opts == {"out": "/tmp/wc", "arch": "90", "archive": ""}
    assert overrides == ["robot=spot", "sim.render.order=pixel_priority"]
    assert tool._options([]) == ({"out": "warpcache", "arch": "90", "archive": ""}, [])
    with pytest.raises(SystemExit, match="'spot' is not key=value"):
        tool._options(["spot"])
