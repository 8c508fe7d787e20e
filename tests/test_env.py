"""The vectorized world on CPU: robot, actions, resets, blow-up guard, settling, contacts.

Small on purpose (8 worlds, tens of steps): the first run compiles Newton's kernels (minutes),
later runs use Warp's kernel cache.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

from conftest import compose
from helpers import assert_random_steps_stay_finite
from gamma_newton.envs.mm_env import MobileManipEnv
from gamma_newton.sim.world import build_robot_builder

pytestmark = pytest.mark.slow

MOTION_STEPS = 10  # 0.2 s at the 50 Hz policy rate


def _env(overrides):
    return MobileManipEnv(compose(["device=cpu", *overrides]))


@pytest.fixture(scope="module")
def env8():
    """Eight cluttered worlds without floor obstacles (so motion tests have room), cameras on."""
    return _env(["env.num_envs=8", "scene.num_obstacles=[0,0]", "seed=3"])


def _idle(env) -> torch.Tensor:
    actions = torch.zeros((env.num_envs, env.num_actions))
    actions[:, -1] = -1.0  # gripper open
    return actions


def test_robot_asset_dofs_joint_names_and_mass(cfg):
    model = build_robot_builder(cfg.robot).finalize(device="cpu")
    assert model.joint_coord_count == 10 and model.joint_dof_count == 10  # D6 (3) + arm (6) + gripper (1)
    names = [label.rsplit("/", 1)[-1] for label in model.joint_label]
    assert names == ["base_se2", "joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "jointGripper"]
    bodies = [label.rsplit("/", 1)[-1] for label in model.body_label]
    masses = dict(zip(bodies, model.body_mass.numpy().astype(float)))
    z1_base = 0.4725  # Z1 link00 is merged into the trunk body
    b1 = masses["trunk"] - z1_base
    z1 = z1_base + sum(m for name, m in masses.items() if name != "trunk")
    expected = cfg.robot.expected_mass
    # Unitree's per-link b1.urdf masses sum to 59.65 kg (the published ~62.6 kg also counts the
    # leg rotors, not in those links); the Z1 links of the source MJCF sum to 5.02 kg (5.22).
    assert b1 == pytest.approx(59.65, abs=0.05)
    assert abs(b1 - expected["b1"]) / expected["b1"] < 0.06
    assert abs(z1 - expected["z1_with_gripper"]) / expected["z1_with_gripper"] < 0.06
    lower, upper = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    np.testing.assert_allclose(upper[3:9], [2.618, 2.967, 0.0, 1.518, 1.344, 2.793], atol=2e-3)
    np.testing.assert_allclose(lower[3:10], [-2.618, 0.0, -2.880, -1.518, -1.344, -2.793, -1.571], atol=2e-3)


def _quat_rotate(q, v):
    """Rotate points v (..., 3) by unit quaternion q = (x, y, z, w)."""
    u, w = q[:3], q[3]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def test_clutter_rests_on_the_receptacle_after_settling(env8):
    """Right after construction every placed object rests on the top: its lowest point is on the
    surface (nothing fell through, nothing sank in or floats), it stayed on the top, and the world
    is at rest. They may not interpenetrate."""
    from gamma_newton.assets import load_object_mesh

    poses = env8.object_poses().numpy().astype(np.float64)
    qd = env8.joint_qd.numpy()
    lay = env8.world.layout
    checked = 0
    for w, scene in enumerate(env8.world.scenes):
        ep = env8.world.episodes[w][0]
        c, s = math.cos(-scene.receptacle_yaw), math.sin(-scene.receptacle_yaw)
        for slot in np.flatnonzero(ep.object_placed):
            name = scene.object_names[slot]
            vertices = load_object_mesh(name)[0].astype(np.float64)
            world = _quat_rotate(poses[w, slot, 3:], vertices) + poses[w, slot, :3]
            lowest = world[:, 2].min()
            assert abs(lowest - scene.top_height) < 0.006, f"world {w} {name}: lowest point {lowest:.4f}, top {scene.top_height:.4f}"
            centre = world.mean(axis=0)
            lx, ly = c * centre[0] - s * centre[1], s * centre[0] + c * centre[1]
            assert abs(lx) < scene.top_half_extents[0] and abs(ly) < scene.top_half_extents[1], f"world {w} {name} left the top"
            checked += 1
        world_qd = qd[lay.qd_world_start[w] : lay.qd_world_start[w + 1]]
        assert np.all(np.isfinite(world_qd))
        # Free-joint velocities are (linear, angular); round objects may still roll slowly.
        objects_qd = world_qd[lay.grip_qd_idx[w] + 1 - lay.qd_world_start[w] :]  # the robot DoFs come first
        linear = objects_qd.reshape(-1, 6)[:, :3]
        assert np.linalg.norm(linear, axis=1).max() < 0.1, f"world {w}: an object still slides or falls"
    assert checked >= 8 * 9  # about ten objects per receptacle


def _world_up_in_body(q) -> np.ndarray:
    """World +z in the frame of unit quaternion q = (x, y, z, w): the third row of its rotation."""
    x, y, z, w = q
    return np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])


def test_objects_keep_their_spawn_orientation_after_settling(env8):
    """Every object is authored in a rest pose (tools/check_assets.py), so settling leaves it as
    spawned: world up in its frame moves by less than 3 deg. The ground-truth grasps are annotated
    with the support plane at the object's z = 0, which only holds in that pose (the teddy, authored
    standing, used to tip over by about 105 deg in every scene)."""
    poses = env8.object_poses().numpy().astype(np.float64)
    checked = 0
    for w, scene in enumerate(env8.world.scenes):
        ep = env8.world.episodes[w][0]
        for slot in np.flatnonzero(ep.object_placed):
            spawned = _world_up_in_body(ep.object_poses[slot, 3:])
            settled = _world_up_in_body(poses[w, slot, 3:])
            tilt = math.degrees(math.acos(float(np.clip(spawned @ settled, -1.0, 1.0))))
            assert tilt < 3.0, f"world {w} {scene.object_names[slot]}: tilted {tilt:.1f} deg while settling"
            checked += 1
    assert checked >= 8 * 9


def test_base_velocity_commands_move_along_heading(env8):
    env8.reset()
    start = env8.base_pose().clone()
    actions = _idle(env8)
    actions[0, 0] = 1.0  # forward
    actions[1, 1] = 1.0  # left
    actions[2, 2] = 1.0  # turn left
    actions[3, 0] = -1.0  # backward
    for _ in range(MOTION_STEPS):
        env8.step(actions)
    end = env8.base_pose()
    for w, (forward_sign, left_sign) in {0: (1, 0), 1: (0, 1), 3: (-1, 0)}.items():
        yaw = float(start[w, 2])
        d = (end[w, :2] - start[w, :2]).numpy()
        forward = float(d @ np.array([math.cos(yaw), math.sin(yaw)]))
        left = float(d @ np.array([-math.sin(yaw), math.cos(yaw)]))
        along, across = (forward_sign * forward, left) if forward_sign else (left_sign * left, forward)
        assert along > 0.1, f"world {w}: moved {along:.3f} m along the command (1 m/s for 0.2 s)"
        assert abs(across) < 0.2 * along, f"world {w}: drifted {across:.3f} m across the command"
    turned = float(end[2, 2] - start[2, 2])
    assert 0.1 < turned <= 0.21, f"yaw rate 1 rad/s for 0.2 s turned {turned:.3f} rad"
    assert float(torch.linalg.norm(end[2, :2] - start[2, :2])) < 0.02
    assert float(torch.linalg.norm(end[4:, :2] - start[4:, :2], dim=1).max()) < 0.01, "idle worlds moved"


def test_arm_residuals_move_the_arm_and_respect_joint_limits(env8):
    env8.reset()
    start = env8.arm_q().clone()
    lower = torch.as_tensor(env8.world.layout.arm_lower)
    upper = torch.as_tensor(env8.world.layout.arm_upper)
    actions = _idle(env8)
    actions[0, 3:9] = 1.0
    actions[1, 3:9] = -1.0
    for _ in range(MOTION_STEPS):
        env8.step(actions)
    moved = env8.arm_q() - start
    scale = env8.cfg.robot.arm_action_scale
    # Idle arms only sag a little under gravity against their PD drives, all worlds alike.
    sag = moved[4]
    assert float(sag.abs().max()) < 0.05
    torch.testing.assert_close(moved[4:], sag.expand_as(moved[4:]), atol=1e-4, rtol=0)
    # Every joint that has room moves in the commanded direction, well beyond the sag.
    room_up = (upper - start[0]) > 0.05
    room_down = (start[1] - lower) > 0.05
    assert torch.all((moved[0] - sag)[room_up] > 0.1), moved[0]
    assert torch.all((moved[1] - sag)[room_down] < -0.1), moved[1]
    # Saturate: targets are clipped to the limits and the joints stay inside them.
    actions[0, 3:9] = 1.0
    actions[1, 3:9] = -1.0
    for _ in range(int(3.0 / scale)):
        env8.step(actions)
    targets = env8.arm_target()
    assert torch.all(targets[0] <= upper + 1e-6) and torch.all(targets[1] >= lower - 1e-6)
    torch.testing.assert_close(targets[0], upper, atol=1e-6, rtol=0)
    torch.testing.assert_close(targets[1], lower, atol=1e-6, rtol=0)
    q = env8.arm_q()
    assert torch.all(q[:2] <= upper + 0.03) and torch.all(q[:2] >= lower - 0.03), q[:2]


def test_random_steps_stay_finite(env8):
    assert_random_steps_stay_finite(env8, 200)


def test_contact_forces_between_robot_and_world(env8):
    env8.reset()
    env8.update_contact_sensor()
    force = env8.robot_contact_force()
    bodies = env8.world.layout.robot_body_idx.shape[1]
    assert force.shape == (env8.num_envs, bodies, 3)
    assert torch.isfinite(force).all()
    # Push world 0's robot into its receptacle: the trunk must feel it.
    scene = env8.world.scenes[0]
    yaw = scene.receptacle_yaw
    q = env8.joint_q
    base_q = env8.world.layout.base_q_idx[0]
    # Put the base just outside the top's long edge, facing it, and drive forward.
    hy = scene.top_half_extents[1]
    offset = hy + 0.45
    q[base_q[0]] = -math.sin(yaw) * offset
    q[base_q[1]] = math.cos(yaw) * offset
    q[base_q[2]] = yaw - math.pi / 2
    actions = _idle(env8)
    actions[0, 0] = 1.0
    peak = 0.0
    for _ in range(15):
        env8.step(actions)
        env8.update_contact_sensor()
        peak = max(peak, float(torch.linalg.norm(env8.robot_contact_force()[0], dim=-1).sum()))
    assert peak > 1.0, f"no contact force while pushing into the receptacle (peak {peak:.3f} N)"
    others = torch.linalg.norm(env8.robot_contact_force()[4:], dim=-1).sum()
    assert torch.isfinite(others)


def test_blow_up_in_one_world_resets_only_that_world(env8):
    env8.reset()
    env8.step(_idle(env8))
    before = env8.nan_reset_count()
    lay = env8.world.layout
    q_before = env8.joint_q.clone()
    qd = env8.joint_qd
    qd[lay.arm_qd_idx[5, 1]] = float("nan")
    env8.step(_idle(env8))
    assert env8.nan_reset_count() == before + 1
    assert env8.blown_up.tolist() == [0, 0, 0, 0, 0, 1, 0, 0]
    assert env8.reset_mask.tolist() == [0, 0, 0, 0, 0, 1, 0, 0]
    assert torch.isfinite(env8.joint_q).all() and torch.isfinite(env8.joint_qd).all()
    assert int(env8.episode_length_buf[5]) == 0 and int(env8.episode_length_buf[4]) == 2
    # The blown-up world restarted from its next pre-generated episode.
    slot = int(env8._episode_slot.numpy()[5])
    expected = env8.world.episodes[5][slot].robot_pose
    got = env8.joint_q[lay.base_q_idx[5]].numpy()
    np.testing.assert_allclose(got, expected, atol=1e-5)
    assert float((env8.joint_q - q_before).abs().max()) < 10.0


def test_partial_reset_leaves_other_worlds_bit_identical():
    """Two identical envs step the same actions; one resets worlds 1 and 2 midway. Every other
    world must stay bit-identical between the two."""
    overrides = ["env.num_envs=4", "scene=non_cluttered", "env.cameras=false", "seed=5"]
    a, b = _env(overrides), _env(overrides)
    generator = torch.Generator().manual_seed(1)
    actions = [torch.rand((4, a.num_actions), generator=generator) * 2 - 1 for _ in range(8)]
    for step, act in enumerate(actions):
        if step == 4:
            a.reset(torch.tensor([1, 2]))
        a.step(act)
        b.step(act)
    lay = a.world.layout
    for w in (0, 3):
        qs, qe = lay.q_world_start[w], lay.q_world_start[w + 1]
        ds, de = lay.qd_world_start[w], lay.qd_world_start[w + 1]
        assert torch.equal(a.joint_q[qs:qe], b.joint_q[qs:qe]), f"world {w} joint_q differs"
        assert torch.equal(a.joint_qd[ds:de], b.joint_qd[ds:de]), f"world {w} joint_qd differs"
        bodies = torch.as_tensor(lay.robot_body_idx[w])
        assert torch.equal(a.body_q[bodies], b.body_q[bodies])
    for w in (1, 2):
        qs, qe = lay.q_world_start[w], lay.q_world_start[w + 1]
        assert not torch.equal(a.joint_q[qs:qe], b.joint_q[qs:qe]), f"world {w} was not reset"


def test_bad_inputs_fail_with_clear_messages():
    with pytest.raises(ValueError, match="num_envs"):
        _env(["env.num_envs=0"])
    with pytest.raises(FileNotFoundError, match="no_such_robot.usda"):
        _env(["env.num_envs=1", "robot.usd=assets/usd/b1z1/no_such_robot.usda"])
    with pytest.raises(ValueError, match=r"sim.cuda_output='fatbin'; use null .*, cubin or ptx"):
        _env(["env.num_envs=1", "sim.cuda_output=fatbin"])
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException, match="b1z1"):
        compose(["robot=no_such_robot"])


def test_steel_solver_is_selectable_and_steps():
    env = _env(["sim=steel", "env.num_envs=2", "scene=non_cluttered", "env.cameras=false", "env.settle_steps=25"])
    assert type(env.solver).__name__ == "SolverSteel"
    start = env.base_pose().clone()
    actions = _idle(env)
    actions[:, 0] = 1.0
    for _ in range(MOTION_STEPS):
        env.step(actions)
    assert torch.isfinite(env.joint_q).all() and torch.isfinite(env.body_q).all()
    yaw = start[:, 2]
    d = env.base_pose()[:, :2] - start[:, :2]
    forward = d[:, 0] * torch.cos(yaw) + d[:, 1] * torch.sin(yaw)
    assert torch.all(forward > 0.05), forward


def test_solver_iteration_limits_are_counted_not_printed(capfd):
    """With one line-search iteration the MuJoCo solve stops at its limit in most worlds: the env counts
    them per step (``solver_overflow_counts``) and MuJoCo-Warp prints nothing, unless asked to."""
    overrides = ["env.num_envs=2", "scene=non_cluttered", "env.cameras=false", "sim.ls_iterations=1", "sim.iterations=1"]
    for printed in (False, True):
        env = _env(overrides + [f"sim.print_iteration_limits={str(printed).lower()}"])
        capfd.readouterr()
        env.step(torch.rand((2, env.num_actions), generator=torch.Generator().manual_seed(0)) * 2 - 1)
        wp.synchronize()
        out = capfd.readouterr().out
        limits, capacity = env.solver_overflow_counts.tolist()
        assert 1 <= limits <= 2 and capacity == 0, (limits, capacity)
        assert ("iterations limit reached" in out) == printed
