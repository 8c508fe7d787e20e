"""Quality of the online grasp fusion on grasp streams recorded in the simulator.

    python tools/eval_fusion.py robot=b1z1 grasp=antipodal eval_fusion.out=DIR

Every world drives the scripted approach (turn to the target, drive to the standoff) from its
episode's spawn. Every ``grasp_every`` steps the gripper depth is rendered, the RoI and the grasp
predictor run, and the predictions go into the fusion module. At the end the target's ground truth
(moved by its pose) is matched against

- ``raw``: the union of all predictions of the episode (what fusion starts from),
- ``fused_all``: every fused grasp, before the cluster verification's mask,
- ``fused``: the valid fused grasps (the policy's state and reward),
- ``last_frame``: the last prediction alone ("GAMMA without fusion").

For each: ``precision_paper`` (0.10 m, 10 deg), ``precision_strict`` (0.02 m, 20 deg), ``coverage``
(strict; share of the ground truth that faced the camera at some prediction step), ``grasps`` per
world and ``redundancy`` (near-duplicates per grasp: other grasps of the same set within the
strict tolerance of it). Writes ``DIR/fusion_eval.json``
and ``DIR/fusion_<object>.png``: the valid fused grasps of one world coloured by score, the removed
ones in grey, over the RoI points.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import hydra  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from omegaconf import MISSING, DictConfig, OmegaConf  # noqa: E402
from tqdm import tqdm  # noqa: E402

from gamma_newton.config import check_section, register_configs  # noqa: E402
from gamma_newton.utils.quaternions import quat_rotate  # noqa: E402
from gamma_newton.utils.runs import run_dir  # noqa: E402

register_configs()


@dataclass
class EvalFusionCfg:
    steps: int = MISSING
    """Policy steps of the scripted approach."""
    grasp_every: int = MISSING
    """Prediction period [policy steps] (paper: 10)."""
    standoff: float = MISSING
    """Base-to-target distance where the approach stops [m]."""
    out: str | None = None
    facing_angle_deg: float = MISSING
    paper_tolerance: list[float] = MISSING
    strict_tolerance: list[float] = MISSING

SETS = ("raw", "fused_all", "fused", "last_frame")




def plot_fused(path: Path, points: np.ndarray, pos: np.ndarray, quat: np.ndarray, score: np.ndarray,
               valid: np.ndarray, title: str) -> None:
    """RoI points and fused grasps (a 2 cm line from the palm side to the grasp point each)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    approach = quat_rotate(torch.as_tensor(quat), torch.tensor([1.0, 0.0, 0.0]).expand(len(quat), 3)).numpy()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    if len(points):
        ax.scatter(*points.T, s=4, c="0.45", alpha=0.6, label="RoI points (last view)")
    cmap = plt.get_cmap("viridis")
    # Fused scores are sums over merged predictions and span decades: a log scale shows them all.
    scores = score[valid] if valid.any() else np.ones(1)
    norm = matplotlib.colors.LogNorm(vmin=max(float(scores.min()), 1e-3), vmax=max(float(scores.max()), 1e-3) * 1.0001)
    for p, a, s, v in zip(pos, approach, score, valid):
        start = p - 0.02 * a
        color = cmap(norm(max(s, norm.vmin))) if v else (0.8, 0.3, 0.3, 0.6)
        ax.plot(*np.stack([start, p]).T, color=color, lw=2.0 if v else 1.0)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=norm)
    fig.colorbar(sm, ax=ax, shrink=0.7, label="fused score (valid, log scale); red = removed by cluster check")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title=title)
    lo, hi = pos.min(0) if len(pos) else np.zeros(3), pos.max(0) if len(pos) else np.ones(3)
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.05)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@hydra.main(version_base=None, config_path="../conf", config_name="eval_fusion")
def main(cfg: DictConfig) -> None:
    check_section(cfg, "eval_fusion", EvalFusionCfg)
    from gamma_newton.envs.mm_env import MobileManipEnv
    from gamma_newton.envs.scripted import approach_actions
    from gamma_newton.perception.pipeline import PerceptionPipeline
    from gamma_newton.perception.fusion import GraspFusion
    from gamma_newton.perception.grasp_annotation import load_ground_truth_grasps
    from gamma_newton.perception.metrics import grasps_in_world, match_matrix

    ecfg = cfg.eval_fusion
    out = run_dir(ecfg.out)
    env = MobileManipEnv(cfg)
    # The fused score's reading (reward.fused_score) only feeds r_go and D_gg, which this tool does not use.
    fusion = GraspFusion.from_config(env.num_envs, env.device, cfg.fusion, seed=int(cfg.seed), reward_score="sum")
    perception = PerceptionPipeline.from_config(env, cfg.perception, cfg.grasp, fusion=fusion)
    camera = perception.camera
    env.reset()
    fusion.reset(env.p_goal_wp)
    n = env.num_envs
    raw = [[] for _ in range(n)]
    cams = []
    last = None
    start = time.perf_counter()
    for step in tqdm(range(int(ecfg.steps)), desc="approach", unit="step", mininterval=1.0):
        env.step(approach_actions(env, standoff=float(ecfg.standoff)))
        if step % int(ecfg.grasp_every):
            continue
        batch = perception.perceive(env)
        pred = {k: v.detach().cpu().clone() for k, v in batch.views().items()}
        last = pred
        cams.append(env.cameras.camera_transforms(camera).cpu().clone())
        for w in range(n):
            f = pred["score"][w] > 0
            raw[w].append((pred["position"][w][f], pred["quat_xyzw"][w][f], pred["score"][w][f]))
    wall = time.perf_counter() - start

    names = sorted({s.object_names[int(env.target_slot[w])] for w, s in enumerate(env.world.scenes)})
    gt = {nm: {k: torch.as_tensor(np.asarray(v)) for k, v in load_ground_truth_grasps(nm, cfg.robot.gripper_name).items()
               if k in ("position", "quat_xyzw")} for nm in names}
    objects = env.object_poses().cpu()
    facing_cos = math.cos(math.radians(ecfg.facing_angle_deg))
    paper_d, paper_a = ecfg.paper_tolerance
    strict_d, strict_a = ecfg.strict_tolerance
    fused = {k: getattr(fusion, k).cpu() for k in ("position", "quat", "score", "valid")}
    totals = {s: defaultdict(lambda: defaultdict(float)) for s in SETS}
    for w in range(n):
        slot = int(env.target_slot[w])
        name = env.world.scenes[w].object_names[slot]
        pose = objects[w, slot]
        g_p, g_q = grasps_in_world(gt[name]["position"], gt[name]["quat_xyzw"], pose)
        approach = quat_rotate(g_q, torch.tensor([1.0, 0.0, 0.0]).expand_as(g_p))
        facing = torch.zeros(len(g_p), dtype=torch.bool)
        for cam in cams:
            to = torch.nn.functional.normalize(g_p - cam[w, :3], dim=-1)
            facing |= (approach * to).sum(-1) >= facing_cos
        stored = fused["score"][w] > 0
        valid = (fused["valid"][w] > 0) & stored
        lf = last["score"][w] > 0
        cat = lambda i, dim: torch.cat([r[i] for r in raw[w]] or [torch.zeros((0, dim) if dim else 0)])  # noqa: E731
        sets = {
            "raw": (cat(0, 3), cat(1, 4), cat(2, 0)),
            "fused_all": (fused["position"][w][stored], fused["quat"][w][stored], fused["score"][w][stored]),
            "fused": (fused["position"][w][valid], fused["quat"][w][valid], fused["score"][w][valid]),
            "last_frame": (last["position"][w][lf], last["quat_xyzw"][w][lf], last["score"][w][lf]),
        }
        for set_name, (p_p, p_q, p_s) in sets.items():
            paper = match_matrix(p_p, p_q, g_p, g_q, max_distance=paper_d, max_angle_deg=paper_a)
            strict = match_matrix(p_p, p_q, g_p, g_q, max_distance=strict_d, max_angle_deg=strict_a)
            for key in ("all", name):
                row = totals[set_name][key]
                row["worlds"] += 1
                row["predicted"] += len(p_p)
                row["matched_paper"] += int(paper.any(1).sum())
                row["score"] += float(p_s.sum())
                row["score_matched_paper"] += float(p_s[paper.any(1)].sum())
                row["matched_strict"] += int(strict.any(1).sum())
                row["facing_gt"] += int(facing.sum())
                row["covered"] += int(strict[:, facing].any(0).sum())
                if len(p_p):
                    twins = match_matrix(p_p, p_q, p_p, p_q, max_distance=strict_d, max_angle_deg=strict_a)
                    row["duplicates"] += int(twins.sum()) - len(p_p)

    def summarise(row):
        ratio = lambda a, b: row[a] / row[b] if row[b] else float("nan")  # noqa: E731
        return {"worlds": int(row["worlds"]), "precision_paper": ratio("matched_paper", "predicted"),
                "precision_strict": ratio("matched_strict", "predicted"),
                "precision_paper_score_weighted": ratio("score_matched_paper", "score"), "coverage": ratio("covered", "facing_gt"),
                "grasps": row["predicted"] / max(row["worlds"], 1), "redundancy": ratio("duplicates", "predicted")}

    result = {s: summarise(totals[s]["all"]) for s in SETS}
    result["per_object"] = {s: {k: summarise(v) for k, v in sorted(totals[s].items()) if k != "all"} for s in SETS}
    result.update({"predictor": cfg.grasp.name, "robot": cfg.robot.name, "device": env.device, "num_envs": n,
                   "steps": int(ecfg.steps), "predictions": len(cams), "wall_s": wall,
                   "dropped_overflow": int(fusion.dropped_overflow.sum()),
                   "dropped_outside": int(fusion.dropped_outside.sum()),
                   "dropped_nonfinite": int(fusion.dropped_nonfinite.sum()),
                   "config": OmegaConf.to_container(cfg, resolve=True)})
    (out / "fusion_eval.json").write_text(json.dumps(result, indent=2))
    print(f"{n} worlds, {len(cams)} predictions each ({cfg.grasp.name}), {wall:.0f} s on {env.device}")
    print(f"{'set':>11} | precision_paper | score-weighted | precision_strict | coverage | grasps/world | "
          f"near-duplicates per grasp")
    for s in SETS:
        r = result[s]
        print(f"{s:>11} | {r['precision_paper']:15.3f} | {r['precision_paper_score_weighted']:14.3f} | "
              f"{r['precision_strict']:16.3f} | {r['coverage']:8.3f} | {r['grasps']:12.1f} | {r['redundancy']:8.2f}")
    # Figure: the world with the most valid fused grasps.
    counts = fusion.num_valid.cpu()
    w = int(counts.argmax())
    name = env.world.scenes[w].object_names[int(env.target_slot[w])]
    stored = fused["score"][w] > 0
    pts = perception.roi.points[w, : int(perception.roi.counts[w])].cpu().numpy()
    figure = out / f"fusion_{name}.png"
    plot_fused(figure, pts, fused["position"][w][stored].numpy(), fused["quat"][w][stored].numpy(),
               fused["score"][w][stored].numpy(), (fused["valid"][w][stored] > 0).numpy(),
               f"{name}: {int(counts[w])} valid fused grasps of {int(stored.sum())} after {len(cams)} views")
    print(f"wrote {out / 'fusion_eval.json'} and {figure}")


if __name__ == "__main__":
    main()
