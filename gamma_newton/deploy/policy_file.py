"""The exported ONNX actor as the runtime reads it: its metadata, the run it belongs to, and the checks
that refuse a file whose observation layout differs from the run's."""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

__all__ = ["CHECKED_KEYS", "OnnxActor", "PolicyFileMismatch", "load_policy_run", "onnx_metadata", "policy_mismatches"]

CHECKED_KEYS = ("robot", "observation_groups", "actor_groups", "state_layout", "grasp_frame", "depth_cameras",
                "depth_scale_m", "action_layout", "action_scales", "arm_joints", "grasp_every", "fusion")
"""``policy_meta.json`` keys that must agree between an ONNX file and the run the runtime is built from:
they fix what each observation entry means and how the actions are scaled."""


class PolicyFileMismatch(ValueError):
    """The ONNX file and the run (or the runtime's own observation) disagree; the message names each
    mismatch and the fix."""


def onnx_metadata(path: Path) -> dict:
    """The ONNX file's ``metadata_props`` with the JSON values decoded (strings stay strings)."""
    import onnx

    model = onnx.load(str(path), load_external_data=False)
    meta = {}
    for prop in model.metadata_props:
        try:
            meta[prop.key] = json.loads(prop.value)
        except json.JSONDecodeError:
            meta[prop.key] = prop.value
    return meta


def policy_mismatches(file_meta: dict, run_meta: dict) -> list[str]:
    """``key: file <value> != run <value>`` for each :data:`CHECKED_KEYS` entry the run has and the file
    lacks or holds differently."""
    problems = []
    for key in CHECKED_KEYS:
        if key not in run_meta:
            continue
        if key not in file_meta:
            problems.append(f"{key}: missing from the ONNX file (run: {run_meta[key]!r})")
        elif json.dumps(file_meta[key], sort_keys=True) != json.dumps(run_meta[key], sort_keys=True):
            problems.append(f"{key}: ONNX file {file_meta[key]!r} != run {run_meta[key]!r}")
    return problems


def load_policy_run(onnx_path: Path, run: Path | None) -> tuple[DictConfig, dict, dict]:
    """(training config, run metadata, ONNX metadata) for the ONNX file ``onnx_path``.

    ``run``: the run folder (``train_config.yaml`` and ``policy_meta.json``), or its ``policy_meta.json``;
    None takes both from the ONNX file itself (``tools/export_onnx.py`` stores the resolved training
    config as ``train_config``). Raises :class:`PolicyFileMismatch` where the file's metadata differs
    from the run's."""
    from gamma_newton.rl.policy import load_run_config

    onnx_path = Path(onnx_path)
    if not onnx_path.is_file():
        raise FileNotFoundError(f"ONNX policy {onnx_path} does not exist (write one with tools/export_onnx.py)")
    file_meta = onnx_metadata(onnx_path)
    if run is None:
        if "train_config" not in file_meta:
            raise PolicyFileMismatch(f"{onnx_path} carries no train_config: pass the run folder it was exported "
                                     f"from, or export it again with tools/export_onnx.py")
        cfg = OmegaConf.create(file_meta["train_config"])
        run_meta = {k: v for k, v in file_meta.items() if k in CHECKED_KEYS}
        return cfg, run_meta, file_meta
    run = Path(run)
    folder = run.parent if run.is_file() else run
    cfg, run_meta = load_run_config(folder)
    problems = policy_mismatches(file_meta, run_meta)
    if problems:
        raise PolicyFileMismatch(f"{onnx_path} was not exported from the run in {folder}:\n  " + "\n  ".join(problems)
                                 + "\nexport the run's checkpoint again (tools/export_onnx.py checkpoint=...), "
                                 "or pass the run folder the file came from")
    return cfg, run_meta, file_meta


class OnnxActor:
    """The exported actor in onnxruntime, called on a batch of observation groups: ``actor(obs)`` with
    ``obs`` a TensorDict or dict of ``state`` (B, D), ``grasp`` (B, K, 10) (or 19, ``task.grasp_relative_features``), ``depth`` (B, C, H, W)
    returns the actions (B, A) as a torch tensor on ``obs``'s device (not clamped). The runtime and
    the recording tool drive their policies through this one class.

    Args:
        path: The ONNX file.
        actor_groups: The observation groups the actor reads, in order (``policy_meta.json``'s
            ``actor_groups``); its 1D groups are concatenated into the ``obs`` input.
        group_ranks: Dimensions per sample of each group (1 for a vector), to tell the 1D groups.
        providers: onnxruntime execution providers (default: the CPU).
    """

    def __init__(self, path: Path, actor_groups: list[str], group_ranks: dict[str, int], providers: list[str] | None = None):
        import onnxruntime as ort

        self.session = ort.InferenceSession(str(path), providers=providers or ["CPUExecutionProvider"])
        self.inputs = {i.name: list(i.shape[1:]) for i in self.session.get_inputs()}
        """ONNX input name -> its per-sample shape."""
        vectors = [g for g in actor_groups if group_ranks.get(g) == 1]
        self.members = {name: (vectors if name == "obs" else [name]) for name in self.inputs}
        """ONNX input name -> the observation groups it takes (concatenated along the last axis)."""
        unknown = [g for members in self.members.values() for g in members if g not in group_ranks]
        if unknown:
            raise PolicyFileMismatch(f"{path} takes inputs {list(self.inputs)}; groups {unknown} are not among the "
                                     f"observation groups {sorted(group_ranks)}")

    def feeds(self, obs) -> dict:
        """The onnxruntime inputs (float32 numpy) of a batch of observation groups."""
        import numpy as np
        import torch

        return {name: torch.cat([obs[g] for g in members], -1).detach().cpu().numpy().astype(np.float32, copy=False)
                for name, members in self.members.items()}

    def __call__(self, obs):
        import torch

        (actions,) = self.session.run(None, self.feeds(obs))
        device = next(iter(obs.values())).device if isinstance(obs, dict) else obs.device
        return torch.from_numpy(actions).to(device)
