"""The gamma-* console scripts: pyproject declares exactly gamma_newton.cli's commands, each names a
script of the checkout, and one runs from another folder with its arguments, as `python tools/X.py`."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from gamma_newton.cli import COMMANDS, REPO, run


def test_pyproject_declares_every_command_and_each_script_exists():
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {name: "gamma_newton.cli:main" for name in COMMANDS}
    for name, script in COMMANDS.items():
        assert (REPO / script).is_file(), name


def _cli(tmp_path: Path, command: str, *args: str) -> subprocess.CompletedProcess:
    code = f"import sys; sys.argv[0] = {command!r}; from gamma_newton.cli import main; main()"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=tmp_path, capture_output=True, text=True, timeout=300)


def test_a_hydra_command_composes_the_checkouts_config_from_another_folder(tmp_path):
    proc = _cli(tmp_path, "gamma-train", "--cfg", "job", "reward=reach_paper", "env.num_envs=3")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "name: reach_paper" in proc.stdout and "num_envs: 3" in proc.stdout


def test_an_argparse_command_gets_its_arguments(tmp_path):
    proc = _cli(tmp_path, "gamma-merge-evals", "--help")
    assert proc.returncode == 0 and "usage: merge_evals.py" in proc.stdout


def test_an_unknown_command_names_the_known_ones():
    with pytest.raises(SystemExit, match="unknown command 'gamma-trian'; known: .*gamma-train"):
        run("gamma-trian", [])
