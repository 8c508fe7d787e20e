"""Export a trained actor (with its PointNet and CNN encoders) to one ONNX file for a robot.

    python tools/export_onnx.py checkpoint=outputs/2026-12-13/10-00-00/model_1499.pt [out=policy.onnx]

Reads ``train_config.yaml`` and ``policy_meta.json`` from the checkpoint's run folder, rebuilds the
actor, loads its weights (``weights_only=True``), writes the ONNX file (dynamic batch; inputs
``obs`` = the state vector, ``grasp`` (B, 128, 10), ``depth`` (B, 2, H, W); output ``actions``;
metadata: observation and action layout, scales, joint names, robot), checks it against torch
with onnxruntime at batch 1 and 64, and prints the largest difference.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402


def build_actor(run: Path, checkpoint: dict):
    """The actor of the run in ``run`` with the checkpoint's weights."""
    import torch
    from rsl_rl.utils import resolve_callable
    from tensordict import TensorDict

    cfg_path, meta_path = run / "train_config.yaml", run / "policy_meta.json"
    for path in (cfg_path, meta_path):
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: export needs the run folder that train.py wrote "
                                    f"(train_config.yaml and policy_meta.json beside the checkpoint)")
    cfg = OmegaConf.load(cfg_path)
    meta = json.loads(meta_path.read_text())
    runner = OmegaConf.to_container(cfg.train.runner, resolve=True)
    shapes = meta["observation_groups"]
    obs = TensorDict({k: torch.zeros((1, *v)) for k, v in shapes.items()}, batch_size=[1])
    actor_cfg = dict(runner["actor"])
    cls = resolve_callable(actor_cfg.pop("class_name"))
    num_actions = len(meta["action_layout"])
    actor = cls(obs, runner["obs_groups"], "actor", num_actions, **actor_cfg)
    actor.load_state_dict(checkpoint["actor_state_dict"])
    actor.eval()
    return actor, meta


@hydra.main(version_base=None, config_path="../conf", config_name="export_onnx")
def main(cfg: DictConfig) -> None:
    from gamma_newton.rl.export import export_onnx
    from gamma_newton.rl.train import load_checkpoint

    path = Path(cfg.checkpoint)
    checkpoint = load_checkpoint(path)
    actor, meta = build_actor(path.parent, checkpoint)
    out = Path(cfg.out) if cfg.out else path.with_name("policy.onnx")
    metadata = {k: json.dumps(v) if not isinstance(v, str) else v for k, v in meta.items()}
    metadata.update({"checkpoint": str(path.name), "iteration": str(checkpoint["iter"]),
                     "inputs": json.dumps(actor.as_onnx().input_names)})
    error = export_onnx(actor, out, metadata=metadata, check_batches=tuple(cfg.check_batches))
    print(f"wrote {out} (inputs {actor.as_onnx().input_names}, output actions[{len(meta['action_layout'])}]); "
          f"largest |onnxruntime - torch| = {error:.2e} at batches {list(cfg.check_batches)}")


if __name__ == "__main__":
    main()
