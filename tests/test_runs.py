"""The command-line tools' shared helpers (gamma_newton/utils/runs.py)."""

from __future__ import annotations

import pytest
import warp as wp

from gamma_newton.utils.runs import resolve_device, run_dir


def test_resolve_device_picks_and_checks():
    assert resolve_device("cpu") == "cpu"
    assert resolve_device("auto") == ("cuda:0" if wp.is_cuda_available() else "cpu")
    with pytest.raises(ValueError, match="unknown device 'tpu'; use auto, cpu, cuda or cuda:N"):
        resolve_device("tpu")
    if wp.is_cuda_available():
        assert resolve_device("cuda") == "cuda:0"
    else:
        with pytest.raises(ValueError, match="no CUDA device is available; use device=cpu or device=auto"):
            resolve_device("cuda:0")


def test_run_dir_creates_the_configured_folder(tmp_path):
    out = run_dir(str(tmp_path / "a" / "b"))
    assert out.is_dir() and out == tmp_path / "a" / "b"


def test_select_variants_keeps_the_order_asked_and_names_what_is_wrong():
    from gamma_newton.utils.runs import select_variants

    variants = {"a": 1, "b": 2, "c": 3}
    assert select_variants("bench_x", variants, None, "+bench_x.variants.NAME=...") == ["a", "b", "c"]
    assert select_variants("bench_x", variants, ["c", "a"], "+bench_x.variants.NAME=...") == ["c", "a"]
    with pytest.raises(ValueError, match=r"bench_x.only=\['d'\]: unknown d; variants: a, b, c \(add one with \+bench_x"):
        select_variants("bench_x", variants, ["d"], "+bench_x.variants.NAME=...")
    with pytest.raises(ValueError, match="empty"):
        select_variants("bench_x", {}, None, "+bench_x.variants.NAME=...")
