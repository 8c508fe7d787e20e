"""The deployment runtime (gamma_newton.deploy) against the simulator: the same actions on recorded
episodes, bad frames rejected without touching its state, mismatched policy files refused."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import REPO, compose

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

RUN = REPO / "checkpoints" / "b1z1" / "gamma"
STEPS = 23  # perception on frames 1, 11 and 21; world 0 holds valid fused grasps from frame 1 on


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The released GAMMA actor exported to ONNX, and 2 worlds x STEPS frames of the simulator driven by
    that ONNX actor one world at a time (the runtime's batch of 1)."""
    from gamma_newton.deploy.policy_file import OnnxActor
    from gamma_newton.deploy.recording import record_env
    from gamma_newton.deploy.runtime import arm_limits_from_usd
    from gamma_newton.envs.gamma_env import GammaEnv
    from gamma_newton.rl.export import export_onnx, run_metadata
    from gamma_newton.rl.policy import build_actor, load_run_config
    from gamma_newton.rl.train import load_checkpoint

    run_cfg, meta = load_run_config(RUN)
    checkpoint = load_checkpoint(RUN / "model_961.pt")
    actor, _ = build_actor(RUN, checkpoint)
    path = tmp_path_factory.mktemp("deploy") / "policy.onnx"
    metadata = run_metadata(meta, run_cfg, checkpoint="model_961.pt", iteration=checkpoint["iter"],
                            input_names=actor.as_onnx().input_names, arm_joint_limits=arm_limits_from_usd(run_cfg.robot))
    export_onnx(actor, path, metadata=metadata, check_batches=(1,))
    # The released run's task and perception on a small scene; no grasp call ends an episode in the window.
    cfg = compose(["device=cpu", "env.num_envs=2", "scene=non_cluttered", "env.settle_steps=0",
                   "task.grasp_action_threshold=2.0", "reward.fused_score=mean"], config_name="train")
    env = GammaEnv(cfg)
    onnx_actor = OnnxActor(path, meta["actor_groups"], {k: len(v) for k, v in meta["observation_groups"].items()})
    arrays = record_env(env, lambda obs: torch.cat([onnx_actor(obs[w:w + 1]) for w in range(env.num_envs)]), STEPS)
    return cfg, meta, path, arrays


def _runtime(recorded, world=0, **kwargs):
    from gamma_newton.deploy import Runtime

    cfg, meta, path, arrays = recorded
    runtime = Runtime(cfg, meta, path, world_index=world, perception_phase=1, **kwargs)
    rows = _rows(arrays, world)
    runtime.reset(arm_targets=arrays["initial_arm_targets"][rows[0]], sample_seed=int(arrays["sample_seed"][rows[0]]))
    return runtime


def _rows(arrays, world):
    return np.flatnonzero(arrays["world"] == world)


def test_runtime_actions_equal_the_simulator_policy_at_every_step(recorded):
    from gamma_newton.deploy import Runtime
    from gamma_newton.deploy.recording import replay

    cfg, meta, path, arrays = recorded
    assert (arrays["sim_fused_valid"][_rows(arrays, 0)][2:] > 0).all(), "world 0 should see valid fused grasps"
    result = replay(arrays, lambda w: Runtime(cfg, meta, path, world_index=w, perception_phase=1), explicit_poses=True)
    assert result["accepted"].all()
    np.testing.assert_allclose(result["actions"], arrays["sim_actions"], atol=1e-4, rtol=0)
    np.testing.assert_allclose(result["arm_targets"], arrays["sim_arm_targets"], atol=1e-5, rtol=0)
    # The fusion of each world is the env's: the same valid grasp counts at every frame.
    np.testing.assert_array_equal(result["fused_valid"], arrays["sim_fused_valid"])
    assert {"perception", "fusion", "observation", "policy", "total"} <= set(result["timings_ms"])


def test_poses_derived_from_the_cameras_match_the_simulator_bodies(recorded):
    """Without Frame.base_pose / gripper_pose the runtime derives them from the camera poses; they
    differ from the bodies by float32 rounding. The actor feeds its previous actions back and
    amplifies such differences where an action is not saturated, so the actions are compared open
    loop here: the runtime is given the simulator's previous actions."""
    from gamma_newton.deploy.recording import frame_from_recording

    arrays = recorded[3]
    runtime = _runtime(recorded)
    for row in _rows(arrays, 0):
        command = runtime.step(frame_from_recording(arrays, row, explicit_poses=False))
        assert command.accepted, command.reason
        # The trunk from the head camera, the grasp frame from the gripper camera (their mounts inverted).
        np.testing.assert_allclose(runtime._base_pose[0].numpy(), arrays["base_pose"][row], atol=2e-6)
        np.testing.assert_allclose(runtime._gripper_pose[0].numpy(), arrays["gripper_pose"][row], atol=2e-6)
        np.testing.assert_allclose(command.actions, arrays["sim_actions"][row], atol=1e-4, rtol=0)
        runtime._previous_actions.copy_(torch.from_numpy(arrays["sim_actions"][row])[None])


def test_grasp_frame_from_the_arm_joints_matches_the_simulator(recorded):
    """With ``gripper_pose_from="arm_joints"`` the grasp frame is the trunk pose (here derived from the
    head camera) carried through the asset's forward kinematics by the recorded arm angles: the
    simulator's grasp frame to float32 rounding, and the actions open loop as with the camera's."""
    from gamma_newton.deploy.recording import frame_from_recording
    from gamma_newton.sim.kinematics import quat_angle

    arrays = recorded[3]
    runtime = _runtime(recorded, gripper_pose_from="arm_joints")
    for row in _rows(arrays, 0):
        command = runtime.step(frame_from_recording(arrays, row, explicit_poses=False))
        assert command.accepted, command.reason
        pose = runtime._gripper_pose
        np.testing.assert_allclose(pose[0, :3].numpy(), arrays["gripper_pose"][row][:3], atol=1e-5)
        assert float(quat_angle(pose[:, 3:], torch.from_numpy(arrays["gripper_pose"][row][3:])[None])) < 1e-4
        np.testing.assert_allclose(command.actions, arrays["sim_actions"][row], atol=1e-4, rtol=0)
        runtime._previous_actions.copy_(torch.from_numpy(arrays["sim_actions"][row])[None])
    with pytest.raises(ValueError, match="gripper_pose_from='wrist'"):
        _runtime(recorded, gripper_pose_from="wrist")


def test_command_scales_actions_as_the_env_does(recorded):
    from gamma_newton.deploy.recording import frame_from_recording

    cfg, _, _, arrays = recorded
    runtime = _runtime(recorded)
    command = runtime.step(frame_from_recording(arrays, 0, explicit_poses=True))
    a, robot = command.actions, cfg.robot
    np.testing.assert_allclose(command.base_velocity, a[:3] * [robot.base_max_lin_vel, robot.base_max_lat_vel,
                                                               robot.base_max_yaw_rate], rtol=1e-6)
    close = a[-1] > 0
    assert command.gripper_close == close
    assert command.gripper_target == (robot.gripper_closed if close else robot.gripper_open)
    assert not command.grasp_call  # task.grasp_action_threshold=2.0 above
    assert command.perceived is False and command.frame_index == 0  # the env's first perception is a step later


def _bad_frames(frame, previous_timestamp):
    """(name, frame, words the reason must hold) for each kind of bad frame."""
    from gamma_newton.utils.quaternions import quat_multiply

    depth_nan = frame.gripper_depth.copy()
    depth_nan[3, 5] = np.nan
    arm_nan = frame.arm_q.copy()
    arm_nan[2] = np.nan
    jumped = frame.gripper_camera_pose.copy()
    jumped[0] += 0.5
    turned = frame.head_camera_pose.copy()
    yaw_40 = torch.tensor([[0.0, 0.0, np.sin(np.radians(20.0)), np.cos(np.radians(20.0))]], dtype=torch.float32)
    turned[3:] = quat_multiply(yaw_40, torch.as_tensor(turned[None, 3:]))[0].numpy()  # 40 deg about the world z
    replace = dataclasses.replace
    return [
        ("missing depth", replace(frame, gripper_depth=None), "missing gripper depth"),
        ("all-invalid depth", replace(frame, head_depth=np.zeros_like(frame.head_depth)), "head depth has no valid pixel"),
        ("out-of-range depth", replace(frame, gripper_depth=np.full_like(frame.gripper_depth, 50.0)), "no valid pixel"),
        ("wrong image size", replace(frame, gripper_depth=frame.gripper_depth[:32]), "shape"),
        ("depth in millimetres", replace(frame, head_depth=(frame.head_depth * 1000).astype(np.uint16)), "dtype uint16"),
        ("NaN depth", replace(frame, gripper_depth=depth_nan), "NaN"),
        ("NaN joint", replace(frame, arm_q=arm_nan), "arm_q holds NaN"),
        ("NaN pose", replace(frame, head_camera_pose=np.full(7, np.nan, np.float32)), "head_camera_pose holds NaN"),
        ("NaN goal", replace(frame, p_goal=np.array([np.nan, 0.0, 0.0])), "p_goal"),
        ("translation jump", replace(frame, gripper_camera_pose=jumped), "jumped"),
        ("rotation jump", replace(frame, head_camera_pose=turned), "deg"),
        ("same timestamp", replace(frame, timestamp=previous_timestamp), "out of order"),
        ("earlier timestamp", replace(frame, timestamp=previous_timestamp - 0.1), "out of order"),
        ("not a frame", {"timestamp": frame.timestamp}, "expected a gamma_newton.deploy.Frame"),
        ("malformed joints", replace(frame, arm_q=np.zeros(3)), "arm_q has 3 values"),
    ]


def test_bad_frames_are_rejected_with_a_reason_and_leave_the_state_intact(recorded):
    """After each bad frame the runtime goes on exactly as if it had never seen it."""
    from gamma_newton.deploy.recording import frame_from_recording

    arrays = recorded[3]
    rows = _rows(arrays, 0)
    runtime = _runtime(recorded)
    for row in rows[:21]:  # two perceptions: a fused set with valid grasps
        assert runtime.step(frame_from_recording(arrays, row, explicit_poses=True)).accepted
    assert runtime.fusion.num_valid[0] > 0
    # Frame 21 is a perception frame: a bad one accepted by mistake would insert grasps.
    good = frame_from_recording(arrays, rows[21], explicit_poses=True)
    for name, frame, words in _bad_frames(good, float(arrays["timestamp"][rows[20]])):
        before = runtime.fused_state
        index, previous = runtime.frame_index, runtime._previous_actions.clone()
        command = runtime.step(frame)
        assert not command.accepted, name
        assert words in command.reason, f"{name}: {command.reason!r}"
        assert np.all(command.base_velocity == 0) and command.actions is None, name
        after = runtime.fused_state
        for key in before:
            np.testing.assert_array_equal(after[key], before[key], err_msg=f"{name} changed the fusion's {key}")
        assert runtime.frame_index == index and torch.equal(runtime._previous_actions, previous), name
    # The good frame still gives the simulator's action, and so does the rest of the episode.
    for row in rows[21:]:
        command = runtime.step(frame_from_recording(arrays, row, explicit_poses=True))
        assert command.accepted and command.perceived == (row == rows[21])
        np.testing.assert_allclose(command.actions, arrays["sim_actions"][row], atol=1e-4, rtol=0)


def test_goal_moved_resets_the_fused_set_with_a_flag(recorded):
    from gamma_newton.deploy.recording import frame_from_recording

    arrays = recorded[3]
    rows = _rows(arrays, 0)
    runtime = _runtime(recorded)
    for row in rows[:3]:
        runtime.step(frame_from_recording(arrays, row, explicit_poses=True))
    assert runtime.fusion.num_valid[0] > 0
    frame = frame_from_recording(arrays, rows[3], explicit_poses=True)
    command = runtime.step(dataclasses.replace(frame, p_goal=frame.p_goal + np.array([0.2, 0.0, 0.0], np.float32)))
    assert command.accepted and "goal_moved" in command.flags
    assert command.fused_valid == 0
    np.testing.assert_allclose(runtime.fusion.center[0].numpy(), frame.p_goal + np.array([0.2, 0.0, 0.0]), atol=1e-6)


def _with_metadata(src: Path, dst: Path, **changes) -> Path:
    import onnx

    model = onnx.load(str(src))
    props = {p.key: p.value for p in model.metadata_props}
    props.update({k: json.dumps(v) for k, v in changes.items()})
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, props)
    onnx.save_model(model, str(dst))
    return dst


def test_policy_file_mismatch_is_refused_naming_it(recorded, tmp_path):
    from gamma_newton.deploy import PolicyFileMismatch, Runtime

    path = recorded[2]
    layout = json.loads((RUN / "policy_meta.json").read_text())["state_layout"]
    swapped = _with_metadata(path, tmp_path / "swapped.onnx", state_layout=[layout[1], layout[0], *layout[2:]])
    with pytest.raises(PolicyFileMismatch, match=r"state_layout: ONNX file .*gripper_q\[1\]', 'arm_q\[6\]"):
        Runtime.from_files(swapped, RUN)
    depth = _with_metadata(path, tmp_path / "depth.onnx",
                           observation_groups={"grasp": [128, 19], "depth": [2, 96, 96], "state": [33]})
    with pytest.raises(PolicyFileMismatch, match=r"observation_groups: ONNX file"):
        Runtime.from_files(depth, RUN / "policy_meta.json")
    # The file's own metadata (layout and training config) is enough to build the runtime.
    runtime = Runtime.from_files(path)
    assert runtime.observations.layout == layout and runtime.grasp_every == 10


def test_runtime_refuses_a_run_whose_observation_it_cannot_build(recorded):
    from gamma_newton.deploy import PolicyFileMismatch, Runtime

    cfg, meta, path, _ = recorded
    with pytest.raises(PolicyFileMismatch, match=r"observation_groups.grasp: run \[64, 19\] != runtime \[128, 19\]"):
        Runtime(cfg, {**meta, "observation_groups": {**meta["observation_groups"], "grasp": [64, 19]}}, path)
    oracle = compose(["device=cpu", "grasp=oracle"], config_name="train")
    with pytest.raises(ValueError, match="grasp='oracle' reads the simulation"):
        Runtime(oracle, meta, path)


def test_recording_round_trips_through_npz(recorded, tmp_path):
    from gamma_newton.deploy.recording import load_recording, save_recording

    arrays = recorded[3]
    save_recording(tmp_path / "rec.npz", arrays, {"perception_phase": 1})
    loaded, meta = load_recording(tmp_path / "rec.npz")
    assert meta == {"perception_phase": 1} and set(loaded) == set(arrays)
    for key in arrays:
        np.testing.assert_array_equal(loaded[key], arrays[key])
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a runtime recording"):
        load_recording(tmp_path / "other.npz")


def test_opencv_conventions_convert_to_the_simulators():
    from gamma_newton.deploy import camera_pose_from_opencv, intrinsics_from_opencv
    from gamma_newton.utils.quaternions import quat_rotate

    # An OpenCV camera looking along world +x (its +z), image down = world -z.
    # Columns of R = camera x, y, z in the world: x = -y_w, y = -z_w, z = +x_w.
    rot = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(rot).as_quat()  # xyzw
    pose = camera_pose_from_opencv(np.array([1.0, 2.0, 3.0, *q]))
    quat = torch.tensor(pose[3:])[None]
    forward = quat_rotate(quat, torch.tensor([[0.0, 0.0, -1.0]]))[0].numpy()  # Newton looks along -Z
    up = quat_rotate(quat, torch.tensor([[0.0, 1.0, 0.0]]))[0].numpy()
    np.testing.assert_allclose(forward, [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(up, [0.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(pose[:3], [1.0, 2.0, 3.0])
    assert intrinsics_from_opencv(50.0, 51.0, 31.5, 31.5) == (50.0, 51.0, 32.0, 32.0)


def test_record_and_replay_tools_agree_on_a_stored_episode(recorded, tmp_path):
    """tools/record.py plays a stored evaluation episode with the ONNX actor; tools/replay.py replays it
    through the runtime, prints the largest action difference and the latency table, exits 0."""
    path = recorded[2]

    def run(script, *overrides):
        return subprocess.run([sys.executable, str(REPO / "tools" / script), *overrides], cwd=REPO,
                              capture_output=True, text=True, timeout=600)

    out = tmp_path / "rec.npz"
    proc = run("record.py", f"checkpoint={RUN / 'model_961.pt'}", "device=cpu", "record.num_episodes=1",
               "record.max_steps=14", f"record.model={path}", f"record.out={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "wrote" in proc.stdout and out.is_file()
    proc = run("replay.py", f"recording={out}", f"model={path}")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "largest |runtime - simulator| action 0 " in proc.stdout
    assert "| perception |" in proc.stdout and "| policy |" in proc.stdout
