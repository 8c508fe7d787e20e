"""Every robot in the registry (``conf/robot/*.yaml``), on the CPU: its asset loads with the joints
its YAML names and about the published mass, and in a small world its base follows body-frame
velocity commands, its arm joints stop at their limits, its gripper opens and closes, and random
actions keep every value finite. A new robot YAML is covered without touching this file.

Small on purpose (three non-cluttered worlds, tens of steps per test).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import REPO, compose
from helpers import assert_random_steps_stay_finite, quat_to_mat

from gamma_newton.envs.mm_env import MobileManipEnv
from gamma_newton.sim.world import build_robot_builder

pytestmark = pytest.mark.slow

ROBOTS = sorted(path.stem for path in (REPO / "conf" / "robot").glob("*.yaml"))
MASS_TOLERANCE = 0.06
"""Relative tolerance of the asset's total mass against the sum of ``robot.expected_mass`` (the
makers' published figures; b1z1's link masses fall 4.6 % short of them, docs/ASSETS.md)."""
MOTION_STEPS = 10  # 0.2 s at the 50 Hz policy rate
LIMIT_TOLERANCE = 0.03  # [rad] how far a joint may stand past its limit at rest (soft limit constraint)
LIMIT_OVERSHOOT = 0.08  # [rad] how far a joint may swing past its limit where its target stops there
LIMIT_REACHED = 0.10  # [rad] how close to its limit a joint driven there must come (gravity sag)
SIGHT_STANDOFF = 1.4  # [m] base to target: near, yet far enough that the arm at its start pose and the
# receptacle's edge leave the target in both views (at 0.85 m neither B1's trunk camera nor Spot's sees it)
SIGHT_TARGET_HEIGHT = 0.7  # [m] targets whose centre is lower: on table-height receptacles (a target on a
# 1 m shelf is below the start pose's gripper camera and above the trunk cameras' view; the policy must look)
MIN_TARGET_PIXELS = 4  # of 64 x 64 (a 10 cm object 1.4 m away covers a few dozen pixels at best)


def _robot_cfg(robot: str):
    return compose(["device=cpu", f"robot={robot}"]).robot


def test_registry_finds_the_robot_yamls():
    assert "b1z1" in ROBOTS and "spot" in ROBOTS, ROBOTS


@pytest.mark.parametrize("robot", ROBOTS)
def test_asset_matches_its_yaml_and_published_mass(robot):
    cfg = _robot_cfg(robot)
    model = build_robot_builder(cfg).finalize(device="cpu")
    n_arm = len(cfg.arm_joints)
    # The D6 base (x, y, yaw), the arm, the gripper's fingers: nothing else moves (legs, torso, head are held).
    fingers = [cfg.gripper_joint, *cfg.gripper_mimic_joints]
    assert model.joint_dof_count == 3 + n_arm + len(fingers) and model.joint_coord_count == 3 + n_arm + len(fingers)
    names = [label.rsplit("/", 1)[-1] for label in model.joint_label]
    assert names == ["base_se2", *cfg.arm_joints, *fingers]
    total = float(model.body_mass.numpy().sum())
    published = sum(cfg.expected_mass.values())
    assert published > 0, f"conf/robot/{robot}.yaml: expected_mass is empty"
    assert abs(total - published) / published < MASS_TOLERANCE, f"{robot}: {total:.2f} kg, published {published:.2f} kg"
    lower, upper = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    arm = slice(3, 3 + n_arm)
    for key in ("arm_init", "arm_stow"):
        pose = np.asarray(getattr(cfg, key))
        assert np.all(pose >= lower[arm]) and np.all(pose <= upper[arm]), f"robot.{key} {pose} outside the limits"
    for key in ("gripper_open", "gripper_closed"):
        for dof in range(3 + n_arm, 3 + n_arm + len(fingers)):
            assert lower[dof] <= getattr(cfg, key) <= upper[dof], f"robot.{key} outside {names[dof - 2]}'s limits"
    for name, cam in cfg.cameras.items():
        assert any(label.rsplit("/", 1)[-1] == cam.body for label in model.body_label), f"camera {name}: no body {cam.body!r}"


@pytest.mark.parametrize("robot", ROBOTS)
def test_opening_moves_the_jaw_to_the_grasp_frames_plus_y_and_the_grasp_point_lies_between(robot):
    """The grasp frame convention every gripper must follow (``robot.grasp_offset``): the grasp body's
    y is the closing axis with the moving jaw (``robot.gripper_joint``) on +y, so opening moves the
    moving jaw's shapes toward +y and the grasp point sits between the open moving jaw and the other
    side: the fixed jaw, or a second finger that mirrors it (``robot.gripper_mimic_joints``)."""
    import newton
    import warp as wp

    cfg = _robot_cfg(robot)
    model = build_robot_builder(cfg).finalize(device="cpu")
    names = [label.rsplit("/", 1)[-1] for label in model.joint_label]
    bodies = [label.rsplit("/", 1)[-1] for label in model.body_label]
    gripper = names.index(cfg.gripper_joint)
    jaw_body = int(model.joint_child.numpy()[gripper])
    grasp_body = bodies.index(cfg.grasp_body)
    followers = [names.index(name) for name in cfg.gripper_mimic_joints]
    shape_body = model.shape_body.numpy()
    jaw_shapes = np.flatnonzero(shape_body == jaw_body)
    assert len(jaw_shapes) > 0, f"{robot}: the moving jaw {bodies[jaw_body]!r} has no collision shapes"
    state = model.state()

    def shapes_in_grasp_frame(position, body):
        q = model.joint_q.numpy().copy()
        for joint in (gripper, *followers):
            q[model.joint_q_start.numpy()[joint]] = position
        newton.eval_fk(model, wp.array(q, dtype=float, device="cpu"), model.joint_qd, state)
        body_q = state.body_q.numpy().astype(np.float64)
        jaw, grasp = body_q[body], body_q[grasp_body]
        shapes = model.shape_transform.numpy()[shape_body == body, :3].astype(np.float64)
        world = shapes @ quat_to_mat(jaw[3:]).T + jaw[:3]
        return (world - grasp[:3]) @ quat_to_mat(grasp[3:]) - np.asarray(cfg.grasp_offset)

    closed, opened = shapes_in_grasp_frame(cfg.gripper_closed, jaw_body), shapes_in_grasp_frame(cfg.gripper_open, jaw_body)
    assert opened[:, 1].mean() - closed[:, 1].mean() > 0.02, f"{robot}: opening moved the jaw {opened[:, 1].mean() - closed[:, 1].mean():+.3f} m along y"
    # The other side: the second finger opened with the first, or the fixed jaw (where the closed moving jaw ends).
    other = [shapes_in_grasp_frame(cfg.gripper_open, int(model.joint_child.numpy()[j])) for j in followers] or [closed]
    assert opened[:, 1].max() > 0.0 > min(o[:, 1].min() for o in other), f"{robot}: the grasp point is not between the jaws"
    for o in other[:len(followers)]:  # a mirrored finger opens to the grasp frame's -y as far as the first one opens to +y
        assert abs(o[:, 1].mean() + opened[:, 1].mean()) < 0.005, f"{robot}: the fingers are not symmetric about the grasp point"


@pytest.fixture(scope="module", params=ROBOTS)
def env3(request):
    """Three non-cluttered worlds without floor obstacles (the motion tests need room), cameras on."""
    cfg = compose(["device=cpu", f"robot={request.param}", "scene=non_cluttered", "scene.num_obstacles=[0,0]",
                   "env.num_envs=3", "env.settle_steps=50", "seed=1"])
    return MobileManipEnv(cfg)


def _idle(env) -> torch.Tensor:
    actions = torch.zeros((env.num_envs, env.num_actions))
    actions[:, -1] = -1.0  # gripper open
    return actions


def test_base_follows_body_frame_velocity_commands(env3):
    env3.reset()
    start = env3.base_pose().clone()
    actions = _idle(env3)
    actions[0, 0] = 1.0  # forward
    actions[1, 1] = -1.0  # right
    actions[2, 2] = 1.0  # turn left
    for _ in range(MOTION_STEPS):
        env3.step(actions)
    end = env3.base_pose()
    robot = env3.cfg.robot
    # A differential base (robot.base_max_lat_vel = 0) holds still under a lateral command.
    for w, (command, max_vel) in {0: (np.array([1.0, 0.0]), robot.base_max_lin_vel),
                                  1: (np.array([0.0, -1.0]), robot.base_max_lat_vel)}.items():
        expected = MOTION_STEPS * env3.step_dt * max_vel
        yaw = float(start[w, 2])
        heading = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        moved_body = heading.T @ (end[w, :2] - start[w, :2]).numpy()
        along = float(moved_body @ command)
        assert abs(float(end[w, 2] - start[w, 2])) < 0.02, f"world {w}: turned while driving straight"
        if max_vel == 0.0:
            assert float(np.linalg.norm(moved_body)) < 0.02, f"world {w}: moved {moved_body} m under a command it cannot follow"
            continue
        assert along > 0.5 * expected, f"world {w}: moved {along:.3f} m along the command, expected ~{expected:.3f}"
        assert abs(float(moved_body @ np.array([-command[1], command[0]]))) < 0.2 * along, f"world {w}: drifted across"
    turned = float(end[2, 2] - start[2, 2])
    expected_turn = MOTION_STEPS * env3.step_dt * env3.cfg.robot.base_max_yaw_rate
    assert 0.5 * expected_turn < turned <= 1.05 * expected_turn, f"turned {turned:.3f} rad, commanded {expected_turn:.3f}"
    assert float(torch.linalg.norm(end[2, :2] - start[2, :2])) < 0.02, "turning on the spot moved the base"


def test_arm_joints_driven_to_their_limits_reach_them_and_stop(env3):
    env3.reset()
    lower = torch.as_tensor(env3.world.layout.arm_lower, dtype=torch.float32)
    upper = torch.as_tensor(env3.world.layout.arm_upper, dtype=torch.float32)
    actions = _idle(env3)
    actions[0, 3:-1] = 1.0
    actions[1, 3:-1] = -1.0
    start = env3.arm_q().clone()
    travel = float(torch.maximum(upper - start[0], start[1] - lower).max())
    steps = math.ceil(travel / env3.cfg.robot.arm_action_scale) + 40  # the targets' ramp, then the drives settle
    for _ in range(steps):
        env3.step(actions, auto_reset=False)
        q = env3.arm_q()
        assert torch.all(q[0] <= upper + LIMIT_OVERSHOOT), f"past the upper limits: {q[0] - upper}"
        assert torch.all(q[1] >= lower - LIMIT_OVERSHOOT), f"past the lower limits: {q[1] - lower}"
    torch.testing.assert_close(env3.arm_target()[0], upper, atol=1e-6, rtol=0)
    torch.testing.assert_close(env3.arm_target()[1], lower, atol=1e-6, rtol=0)
    q = env3.arm_q()
    assert torch.all(q[0] <= upper + LIMIT_TOLERANCE) and torch.all(q[1] >= lower - LIMIT_TOLERANCE), q[:2]
    assert torch.all((upper - q[0]).abs() < LIMIT_REACHED), f"short of the upper limits by {upper - q[0]}"
    assert torch.all((q[1] - lower).abs() < LIMIT_REACHED), f"short of the lower limits by {q[1] - lower}"
    for _ in range(5):  # held there: the joints no longer move
        env3.step(actions, auto_reset=False)
    torch.testing.assert_close(env3.arm_q()[:2], q[:2], atol=0.01, rtol=0)


def test_gripper_closes_and_opens(env3):
    env3.reset()
    robot = env3.cfg.robot
    actions = _idle(env3)
    # A tenth of the travel, at most 0.05 (rad for a hinged jaw, m for a finger).
    atol = min(0.05, 0.1 * abs(robot.gripper_open - robot.gripper_closed))
    followers = torch.as_tensor(env3.world.layout.grip_mimic_q_idx, dtype=torch.long)

    def fingers():  # (N, 1 + mimic joints): the driven finger, then those that follow it
        return torch.cat([env3.gripper_q()[:, None], env3.joint_q[followers]], -1)

    np.testing.assert_allclose(fingers().numpy(), robot.gripper_open, atol=atol)
    actions[:, -1] = 1.0
    for _ in range(2 * MOTION_STEPS):
        env3.step(actions, auto_reset=False)
    np.testing.assert_allclose(fingers().numpy(), robot.gripper_closed, atol=atol)
    actions[:, -1] = -1.0
    for _ in range(2 * MOTION_STEPS):
        env3.step(actions, auto_reset=False)
    np.testing.assert_allclose(fingers().numpy(), robot.gripper_open, atol=atol)
    for _ in range(2 * MOTION_STEPS):  # closed again, then a reset: every finger starts the episode open
        env3.step(-actions, auto_reset=False)
    env3.reset()
    np.testing.assert_allclose(fingers().numpy(), robot.gripper_open, atol=1e-6)


def test_both_cameras_see_the_target_when_facing_it(env3):
    """The base put SIGHT_STANDOFF from a table-height target and facing it, the arm at
    ``robot.arm_init``: in each camera, taking the target out of the world changes at least
    MIN_TARGET_PIXELS of depth, and where it changes the target was the nearer surface."""
    import newton

    env3._episode_slot.zero_()  # the same episodes (the bank's second) whatever the tests before reset
    env3.reset()
    rows = torch.arange(env3.num_envs)
    centre = env3.target_centre()
    on_table = centre[:, 2] < SIGHT_TARGET_HEIGHT
    assert on_table.any(), f"no table-height target among the test's episodes (centres at {centre[:, 2].tolist()} m)"
    base = env3.base_pose()
    bearing = torch.atan2(centre[:, 1] - base[:, 1], centre[:, 0] - base[:, 0])
    q = env3.joint_q
    base_q = torch.as_tensor(env3.world.layout.base_q_idx, dtype=torch.long)
    q[base_q[:, 0]] = centre[:, 0] - SIGHT_STANDOFF * torch.cos(bearing)
    q[base_q[:, 1]] = centre[:, 1] - SIGHT_STANDOFF * torch.sin(bearing)
    q[base_q[:, 2]] = bearing

    def depth_now() -> torch.Tensor:  # (camera, N, H, W)
        newton.eval_fk(env3.model, env3.state_0.joint_q, env3.state_0.joint_qd, env3.state_0)
        env3.cameras.render(env3.state_0)
        return env3.cameras.depth.clone()

    with_target = depth_now()
    target_q = torch.as_tensor(env3.world.layout.obj_q_idx, dtype=torch.long)[rows, env3.target_slot.long()]
    q[target_q] += 50.0  # 50 m away in x: out of every sensor's range
    without = depth_now()
    env3.reset()  # the next test finds an episode's start, not a teleported robot
    for c, name in enumerate(env3.cameras.names):
        changed = (with_target[c] - without[c]).abs() > 1e-3
        seen = changed.flatten(1).sum(1)
        assert torch.all(seen[on_table] >= MIN_TARGET_PIXELS), f"{name} camera: target pixels per world {seen.tolist()}"
        nearer = (with_target[c] > 0) & ((without[c] == 0) | (with_target[c] < without[c]))
        assert torch.all(nearer[changed]), f"{name} camera: the target is behind something it replaced"


def test_grasp_frame_kinematics_match_the_simulator(env3):
    """The batched kinematics that the oracle and the IK use (``sim/kinematics.py``) read this
    robot's chain (joint frames, axes, the grasp offset) as Newton does."""
    import newton
    import warp as wp

    from gamma_newton.sim.kinematics import ArmKinematics, quat_angle
    from gamma_newton.utils.quaternions import quat_rotate

    model, layout, robot = env3.world.model, env3.world.layout, env3.cfg.robot
    kin = ArmKinematics.from_model(model, layout, robot, "cpu")
    generator = torch.Generator().manual_seed(0)
    n = env3.num_envs
    arm = kin.arm_lower + (kin.arm_upper - kin.arm_lower) * torch.rand((n, kin.num_arm), generator=generator)
    base = torch.cat([2.0 * torch.rand((n, 2), generator=generator) - 1.0, 6.0 * torch.rand((n, 1), generator=generator) - 3.0], -1)
    pose = kin.forward(base, arm)
    q = model.joint_q.numpy().copy()
    for w in range(n):
        q[layout.base_q_idx[w]] = base[w].numpy()
        q[layout.arm_q_idx[w]] = arm[w].numpy()
    state = model.state()
    newton.eval_fk(model, wp.array(q, dtype=wp.float32, device="cpu"), model.joint_qd, state)
    body_q = torch.as_tensor(state.body_q.numpy())
    offset = torch.tensor(list(robot.grasp_offset), dtype=torch.float32)
    for w in range(n):
        body = body_q[int(layout.grasp_body_idx[w])]
        assert float(torch.linalg.norm(body[:3] + quat_rotate(body[3:], offset) - pose[w, :3])) < 1e-4
        assert float(quat_angle(body[3:], pose[w, 3:])) < 1e-4


def test_random_actions_stay_finite(env3):
    assert_random_steps_stay_finite(env3, 60, check_each_step=True)


def test_two_training_iterations_and_an_onnx_export_for_every_robot(tmp_path):
    """``train.py -m robot=<every robot>``: GAMMA (reward=o2g) trains two iterations per robot, each
    job in its own folder, then ``tools/export_onnx.py -m`` exports every actor; the ONNX file names
    the robot and its action layout, and onnxruntime matches torch."""
    def run(script: str, *overrides: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, str(REPO / script), "-m", *overrides], cwd=REPO, capture_output=True,
                              text=True, timeout=1200)

    trained = run("train.py", f"robot={','.join(ROBOTS)}", "reward=o2g", "device=cpu", "env.num_envs=2",
                  "env.settle_steps=50", "train.max_iterations=2", "train.runner.num_steps_per_env=4",
                  f"hydra.sweep.dir={tmp_path}")
    assert trained.returncode == 0, trained.stdout[-2000:] + trained.stderr[-3000:]
    jobs = [tmp_path / str(i) for i in range(len(ROBOTS))]
    assert sum(line.startswith("it ") for line in trained.stdout.splitlines()) == 2 * len(ROBOTS)
    exported = run("tools/export_onnx.py", "checkpoint=" + ",".join(str(job / "model_1.pt") for job in jobs),
                   f"hydra.sweep.dir={tmp_path / 'export'}")
    assert exported.returncode == 0, exported.stderr[-3000:]
    errors = [float(part.split()[0]) for part in exported.stdout.split("largest |onnxruntime - torch| = ")[1:]]
    assert len(errors) == len(ROBOTS) and max(errors) < 1e-4, errors
    import onnx

    for robot, job in zip(ROBOTS, jobs):
        meta = json.loads((job / "policy_meta.json").read_text())
        assert meta["robot"] == robot
        props = {p.key: p.value for p in onnx.load(job / "policy.onnx").metadata_props}
        assert props["robot"] == robot and json.loads(props["action_layout"]) == meta["action_layout"]
        arm = _robot_cfg(robot).arm_joints
        assert json.loads(props["arm_joints"]) == list(arm), f"{robot}: {props['arm_joints']}"
