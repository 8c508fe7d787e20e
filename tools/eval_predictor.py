"""Precision and coverage of a grasp predictor on rendered approach views.

    python tools/eval_predictor.py robot=b1z1 grasp=oracle eval.views=200 eval.out=DIR

Each view places a robot (kinematically, in its world) at a random bearing 0.75-1.1 m from its
target, facing it with some heading noise and a perturbed arm, renders the gripper depth, runs RoI
+ predictor, and compares the predicted grasps with the target's ground truth (moved by the target's
pose). Writes ``DIR/predictor.json``:

- ``precision_paper``: share of predicted grasps within 0.10 m and 10 deg of some ground-truth grasp
- ``precision_strict``: the same at 0.02 m and 20 deg
- ``coverage``: share of the camera-facing ground-truth grasps matched by some prediction (strict)
- ``grasps_per_view``, ``ms_per_call`` (RoI + predictor for all worlds of one round), per-object rows.

``eval.dump=true`` also writes ``DIR/predictions.npz``, one row per predicted grasp, for looking at
why predictions miss: ``view`` (int), ``object`` (target name), ``position`` (3,) / ``quat_xyzw``
(4,) / ``width`` / ``score`` in the target's frame (the ground truth's), ``camera`` (3,) the camera's
position in the target's frame, ``target_pose`` (7,) the target's world pose (xyz, quat xyzw), and against the ground truth: ``gt_distance`` [m] to the nearest
ground-truth position, ``gt_angle_deg`` the smallest rotation angle (gripper symmetry included) to a
ground-truth grasp within the paper distance (NaN: none within it) and ``gt_index`` that grasp's
row in the target's ground-truth file (-1: none).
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

import newton  # noqa: E402
from gamma_newton.config import check_section, register_configs  # noqa: E402
from gamma_newton.utils.quaternions import quat_rotate  # noqa: E402
from gamma_newton.utils.runs import run_dir, synchronize  # noqa: E402

register_configs()


@dataclass
class EvalPredictorCfg:
    views: int = MISSING
    """Views to evaluate (rounds of num_envs views each, rounded up)."""
    out: str | None = None
    distance: list[float] = MISSING
    """[min, max] distance of the robot base from the target [m]."""
    heading_noise_deg: float = MISSING
    """Standard deviation of the base heading around facing the target [deg]."""
    arm_noise: float = MISSING
    """Uniform +- perturbation of the arm joints around arm_init [rad]."""
    facing_angle_deg: float = MISSING
    """Ground truth whose approach axis is within this angle of the camera ray counts for coverage."""
    paper_tolerance: list[float] = MISSING
    """[distance m, angle deg] of GraspSR (0.10, 10)."""
    strict_tolerance: list[float] = MISSING
    """[distance m, angle deg] (0.02, 20)."""
    dump: bool = False
    """Also write DIR/predictions.npz: every predicted grasp in its target's frame with its nearest
    ground truth (see the module docstring)."""




def _place_views(env, rng: np.random.Generator, cfg) -> None:
    """Put every world's robot at a random approach pose toward its target (no physics step)."""
    from gamma_newton.sim.scene import Box, disc_hits_box

    lay = env.world.layout
    q = env.joint_q
    goals = env.p_goal.cpu().numpy()
    init = np.asarray(env.cfg.robot.arm_init, dtype=np.float64)
    lo, hi = lay.arm_lower, lay.arm_upper
    for w, scene in enumerate(env.world.scenes):
        top = Box((0.0, 0.0, 0.0), (*scene.top_half_extents, 0.0), scene.receptacle_yaw)
        blockers = (top, *scene.obstacles)
        pose = env.world.episodes[w][0].robot_pose
        for _ in range(200):
            bearing = rng.uniform(-math.pi, math.pi)
            d = rng.uniform(*cfg.distance)
            x, y = goals[w, 0] + d * math.cos(bearing), goals[w, 1] + d * math.sin(bearing)
            yaw = bearing + math.pi + math.radians(cfg.heading_noise_deg) * rng.normal()
            front = (x + 0.45 * math.cos(yaw), y + 0.45 * math.sin(yaw))
            if any(disc_hits_box(x, y, 0.3, b) or disc_hits_box(*front, 0.12, b) for b in blockers):
                continue
            pose = (x, y, yaw)
            break
        for j, idx in enumerate(lay.base_q_idx[w]):
            q[idx] = float(pose[j])
        arm = np.clip(init + rng.uniform(-cfg.arm_noise, cfg.arm_noise, init.shape), lo, hi)
        for j, idx in enumerate(lay.arm_q_idx[w]):
            q[idx] = float(arm[j])
    newton.eval_fk(env.model, env.state_0.joint_q, env.state_0.joint_qd, env.state_0)


def _dump_rows(dump, view, name, pose, camera, p_p, p_q, width, score, gt, max_distance) -> None:
    """Append one view's predictions, moved into the target's frame, with their nearest ground truth."""
    from gamma_newton.perception.metrics import nearest_ground_truth
    from gamma_newton.utils.quaternions import quat_conjugate, quat_multiply

    inv = quat_conjugate(pose[3:]).expand(len(p_p), 4)
    local_p = quat_rotate(inv, p_p - pose[:3])
    local_q = quat_multiply(inv, p_q)
    eye = quat_rotate(quat_conjugate(pose[3:])[None], (camera[:3] - pose[:3])[None])[0]
    distance, angle, index = nearest_ground_truth(local_p, local_q, gt["position"], gt["quat_xyzw"], max_distance=max_distance)
    rows = {"view": np.full(len(p_p), view), "object": np.full(len(p_p), name), "position": local_p.numpy(),
            "quat_xyzw": local_q.numpy(), "width": width.numpy(), "score": score.numpy(),
            "camera": np.repeat(eye.numpy()[None], len(p_p), 0),
            "target_pose": np.repeat(pose.numpy()[None], len(p_p), 0), "gt_distance": distance.numpy(),
            "gt_angle_deg": angle.numpy(), "gt_index": index.numpy()}
    for key, value in rows.items():
        dump[key].append(value)


def _dump_arrays(dump) -> dict:
    """The dumped rows as one array per key (empty arrays without predictions)."""
    if not dump:
        return {"view": np.zeros(0, np.int64), "object": np.zeros(0, "<U16"), "position": np.zeros((0, 3), np.float32),
                "quat_xyzw": np.zeros((0, 4), np.float32)}
    return {key: np.concatenate(values) for key, values in dump.items()}


@hydra.main(version_base=None, config_path="../conf", config_name="eval_predictor")
def main(cfg: DictConfig) -> None:
    from gamma_newton.envs.mm_env import MobileManipEnv
    from gamma_newton.perception.pipeline import PerceptionPipeline
    from gamma_newton.perception.grasp_annotation import load_ground_truth_grasps
    from gamma_newton.perception.metrics import grasps_in_world, match_matrix

    check_section(cfg, "eval", EvalPredictorCfg)
    out = run_dir(cfg.eval.out)
    env = MobileManipEnv(cfg)
    perception = PerceptionPipeline.from_config(env, cfg.perception, cfg.grasp)
    camera = perception.camera
    names = sorted({n for s in env.world.scenes for n in s.object_names})
    gt = {n: {k: torch.as_tensor(np.asarray(v)) for k, v in load_ground_truth_grasps(n, cfg.robot.gripper_name).items()
              if k in ("position", "quat_xyzw")} for n in names}
    rounds = max(1, math.ceil(cfg.eval.views / env.num_envs))
    rng = np.random.default_rng(int(cfg.seed))
    facing_cos = math.cos(math.radians(cfg.eval.facing_angle_deg))
    paper_d, paper_a = cfg.eval.paper_tolerance
    strict_d, strict_a = cfg.eval.strict_tolerance
    totals = defaultdict(lambda: defaultdict(float))
    call_ms = []
    views = 0
    dump = defaultdict(list)
    for _ in tqdm(range(rounds), desc="views", unit="round", mininterval=1.0):
        _place_views(env, rng, cfg.eval)
        env.cameras.render(env.state_0)
        synchronize(env.device)
        start = time.perf_counter()
        batch = perception.predict(env)
        synchronize(env.device)
        call_ms.append(1e3 * (time.perf_counter() - start))
        pred = {k: v.detach().cpu() for k, v in batch.views().items()}
        objects = env.object_poses().cpu()
        cams = env.cameras.camera_transforms(camera).cpu()
        for w in range(env.num_envs):
            if views >= cfg.eval.views:
                break
            views += 1
            slot = int(env.target_slot[w])
            name = env.world.scenes[w].object_names[slot]
            pose = objects[w, slot]
            g_p, g_q = grasps_in_world(gt[name]["position"], gt[name]["quat_xyzw"], pose)
            approach = quat_rotate(g_q, torch.tensor([1.0, 0.0, 0.0]).expand_as(g_p))
            to = torch.nn.functional.normalize(g_p - cams[w, :3], dim=-1)
            facing = (approach * to).sum(-1) >= facing_cos
            filled = pred["score"][w] > 0
            p_p, p_q = pred["position"][w][filled], pred["quat_xyzw"][w][filled]
            paper = match_matrix(p_p, p_q, g_p, g_q, max_distance=paper_d, max_angle_deg=paper_a)
            strict = match_matrix(p_p, p_q, g_p, g_q, max_distance=strict_d, max_angle_deg=strict_a)
            for key in ("all", name):
                row = totals[key]
                row["views"] += 1
                row["predicted"] += int(filled.sum())
                row["matched_paper"] += int(paper.any(1).sum())
                row["matched_strict"] += int(strict.any(1).sum())
                row["facing_gt"] += int(facing.sum())
                row["covered"] += int(strict[:, facing].any(0).sum())
            if cfg.eval.dump and len(p_p):
                _dump_rows(dump, views - 1, name, pose, cams[w], p_p, p_q, pred["width"][w][filled],
                           pred["score"][w][filled], gt[name], paper_d)

    def summarise(row):
        ratio = lambda a, b: row[a] / row[b] if row[b] else float("nan")  # noqa: E731
        return {"views": int(row["views"]), "precision_paper": ratio("matched_paper", "predicted"),
                "precision_strict": ratio("matched_strict", "predicted"), "coverage": ratio("covered", "facing_gt"),
                "grasps_per_view": row["predicted"] / max(row["views"], 1)}

    result = summarise(totals["all"])
    result.update({"predictor": cfg.grasp.name, "robot": cfg.robot.name, "device": env.device, "num_envs": env.num_envs,
                   "ms_per_call": float(np.median(call_ms)), "ms_per_call_all": call_ms,
                   "per_object": {n: summarise(totals[n]) for n in sorted(totals) if n != "all"},
                   "config": OmegaConf.to_container(cfg, resolve=True)})
    (out / "predictor.json").write_text(json.dumps(result, indent=2))
    if cfg.eval.dump:
        np.savez_compressed(out / "predictions.npz", **_dump_arrays(dump))
    print(f"{cfg.grasp.name}: precision_paper {result['precision_paper']:.3f}, precision_strict "
          f"{result['precision_strict']:.3f}, coverage {result['coverage']:.3f}, {result['grasps_per_view']:.1f} "
          f"grasps/view over {views} views, {result['ms_per_call']:.2f} ms per call ({env.num_envs} worlds); "
          f"wrote {out / 'predictor.json'}")
    for n, row in result["per_object"].items():
        print(f"  {n:>10}: views {row['views']:4d}  precision_paper {row['precision_paper']:.3f}  "
              f"precision_strict {row['precision_strict']:.3f}  coverage {row['coverage']:.3f}")


if __name__ == "__main__":
    main()
