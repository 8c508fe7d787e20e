"""The oracle grasp predictor against a numpy reference of the camera-facing ground-truth set."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from gamma_newton.perception.grasps import GraspBatch
from gamma_newton.perception.ground_truth import GroundTruthGrasps
from gamma_newton.perception.oracle import OraclePredictor

from conftest import TEST_DEVICE as DEVICE  # noqa: E402
from helpers import quat_to_mat  # noqa: E402


def _quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def _unit_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@pytest.fixture
def case():
    rng = np.random.default_rng(0)
    gt = {name: {"position": rng.uniform(-0.05, 0.05, (g, 3)), "quat_xyzw": _unit_quats(rng, g),
                 "width": rng.uniform(0.02, 0.07, g), "score": rng.uniform(0.1, 1.0, g)}
          for name, g in (("a", 40), ("b", 30))}
    slots = [("a", "b"), ("b", "a"), ("b", "b")]
    target = np.array([0, 1, 1], dtype=np.int32)
    bodies = np.concatenate([rng.normal(0, 0.5, (6, 3)), _unit_quats(rng, 6)], axis=1).astype(np.float32)
    object_body = np.arange(6, dtype=np.int32).reshape(3, 2)
    cameras = np.concatenate([rng.normal(0, 0.5, (3, 3)) + [0, 0, 1.5], _unit_quats(rng, 3)], axis=1).astype(np.float32)
    centers = bodies[object_body[np.arange(3), target], :3]
    return gt, slots, target, bodies, object_body, cameras, centers


def _reference(gt, slots, target, bodies, object_body, cameras, facing_cos):
    """Per world: the target's ground-truth grasps in the world frame that face the camera."""
    out = []
    for w in range(len(slots)):
        name = slots[w][target[w]]
        pose = bodies[object_body[w, target[w]]].astype(np.float64)
        rot = quat_to_mat(pose[3:])
        p = gt[name]["position"] @ rot.T + pose[:3]
        q = np.array([_quat_mul(pose[3:], g) for g in gt[name]["quat_xyzw"]])
        approach = np.array([quat_to_mat(qq)[:, 0] for qq in q])
        to = p - cameras[w, :3]
        facing = np.sum(approach * to / np.linalg.norm(to, axis=1, keepdims=True), axis=1) >= facing_cos
        out.append((p[facing], q[facing], gt[name]["width"][facing], gt[name]["score"][facing]))
    return out


def _predict(case, capacity=64, **kw):
    gt, slots, target, bodies, object_body, cameras, centers = case
    params = dict(facing_angle_deg=70.0, position_noise=0.0, rotation_noise_deg=0.0, outlier_fraction=0.0,
                  outlier_radius=0.1, max_tries=32, seed=3)
    params.update(kw)
    oracle = OraclePredictor(GroundTruthGrasps(slots, gt, DEVICE), **params)
    batch = GraspBatch.allocate(len(slots), capacity, DEVICE)
    args = (wp.array(bodies, dtype=wp.transform, device=DEVICE), wp.array(object_body, dtype=wp.int32, device=DEVICE),
            wp.array(target, dtype=wp.int32, device=DEVICE), wp.array(cameras, dtype=wp.transform, device=DEVICE),
            wp.array(centers.astype(np.float32), dtype=wp.vec3, device=DEVICE))
    oracle.predict(*args, batch)
    return oracle, batch, args


def _nearest(ref_p, ref_q, p, q):
    dist = np.linalg.norm(ref_p - p, axis=1)
    angle = 2 * np.arccos(np.clip(np.abs(ref_q @ q), 0, 1))
    return dist, angle


def test_noise_free_oracle_returns_exactly_the_camera_facing_ground_truth(case):
    oracle, batch, _ = _predict(case)
    ref = _reference(*case[:6], oracle.facing_cos)
    out = {k: v.cpu() for k, v in batch.views().items()}
    for w, (rp, rq, rwid, rs) in enumerate(ref):
        assert len(rp) > 0
        filled = out["score"][w].numpy() > 0
        assert filled.mean() > 0.9, "most slots should find a facing grasp in 32 tries"
        for m in np.flatnonzero(filled):
            dist, angle = _nearest(rp, rq, out["position"][w, m].numpy(), out["quat_xyzw"][w, m].numpy())
            k = int(np.argmin(dist + angle))
            assert dist[k] < 1e-5 and angle[k] < 1e-3
            assert out["width"][w, m].item() == pytest.approx(rwid[k], abs=1e-6)
            assert out["score"][w, m].item() == pytest.approx(rs[k], abs=1e-6)
        # Sampling covers the facing set, not one grasp over and over.
        assert len({round(float(v), 6) for v in out["score"][w][filled].numpy()}) > min(len(rp), 10) // 2


def test_noise_and_outliers_have_the_configured_statistics(case):
    oracle, batch, _ = _predict(case, capacity=512, position_noise=0.01, rotation_noise_deg=5.0)
    ref = _reference(*case[:6], oracle.facing_cos)
    out = {k: v.cpu() for k, v in batch.views().items()}
    errors, angles = [], []
    for w, (rp, rq, _, _) in enumerate(ref):
        for m in np.flatnonzero(out["score"][w].numpy() > 0):
            p, q = out["position"][w, m].numpy(), out["quat_xyzw"][w, m].numpy()
            # The source grasp is the one with the same width and score.
            k = int(np.argmin(np.abs(ref[w][3] - out["score"][w, m].item()) + np.abs(ref[w][2] - out["width"][w, m].item())))
            errors.append(p - rp[k])
            angles.append(2 * np.arccos(min(abs(float(rq[k] @ q)), 1.0)))
    errors = np.array(errors)
    assert 0.008 < errors.std() < 0.012
    mean_angle = np.degrees(np.mean(angles))
    assert 3.0 < mean_angle < 5.0  # E|N(0, 5 deg)| = 4.0 deg
    _, batch, _ = _predict(case, outlier_fraction=1.0)
    out = {k: v.cpu() for k, v in batch.views().items()}
    centers = case[6]
    dist = np.linalg.norm(out["position"].numpy() - centers[:, None, :], axis=-1)
    assert np.all(dist <= 0.1 + 1e-6) and np.all(out["score"].numpy() >= 0.05)
    np.testing.assert_allclose(np.linalg.norm(out["quat_xyzw"].numpy(), axis=-1), 1.0, atol=1e-5)


def test_each_call_draws_fresh_samples_and_missing_ground_truth_fails(case):
    oracle, batch, args = _predict(case)
    first = batch.views()["position"].cpu().clone()
    oracle.predict(*args, batch)
    assert not np.array_equal(first.numpy(), batch.views()["position"].cpu().numpy())
    gt, slots = case[0], case[1]
    with pytest.raises(ValueError, match="annotate_grasps"):
        GroundTruthGrasps(slots, {"a": gt["a"]}, DEVICE)


@pytest.mark.slow
def test_oracle_on_the_shipped_ground_truth_in_a_built_world():
    """With the real annotations: every oracle grasp sits on the world's target and faces its camera."""
    from conftest import compose
    from gamma_newton.envs.mm_env import MobileManipEnv

    env = MobileManipEnv(compose(["device=cpu", "env.num_envs=3", "scene=non_cluttered", "env.settle_steps=25"]))
    oracle = OraclePredictor.for_env(env, facing_angle_deg=75.0, position_noise=0.0,
                                     rotation_noise_deg=0.0, outlier_fraction=0.0, outlier_radius=0.1)
    batch = GraspBatch.allocate(env.num_envs, 32, env.device)
    oracle.predict_env(env, None, batch)
    out = {k: v.cpu().numpy() for k, v in batch.views().items()}
    cameras = env.cameras.camera_transforms("gripper").cpu().numpy()
    for w in range(env.num_envs):
        filled = out["score"][w] > 0
        assert filled.sum() > 16
        scene = env.world.scenes[w]
        half = np.array(load_half_extents(scene.object_names[int(env.target_slot[w])]))
        # Grasp points lie within the target's bounding sphere (plus the fingertip offset).
        dist = np.linalg.norm(out["position"][w][filled] - env.p_goal[w].cpu().numpy(), axis=1)
        assert np.all(dist < np.linalg.norm(half) + 0.03), dist.max()
        approach = np.array([quat_to_mat(q)[:, 0] for q in out["quat_xyzw"][w][filled]])
        to = out["position"][w][filled] - cameras[w, :3]
        cos = np.sum(approach * to / np.linalg.norm(to, axis=1, keepdims=True), axis=1)
        assert np.all(cos >= oracle.facing_cos - 1e-5)


def load_half_extents(name):
    from gamma_newton.assets import load_object_index

    return load_object_index()[name].info.half_extents
