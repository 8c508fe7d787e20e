"""Build N mobile-manipulation worlds into one Newton model.

Every world has the same body and joint layout (robot + one free body per object slot), which is
what SolverMuJoCo's batched worlds require; what differs per world is geometry: the receptacle and
obstacle boxes (static shapes) and which mesh sits in each object slot. See ``sim/scene.py`` for
what is fixed per world and what changes per episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp
from omegaconf import OmegaConf

import newton
from gamma_newton.assets import asset_path, load_object_index, load_object_mesh, mesh_volume, resolve_object_pool
from gamma_newton.config import Config, RobotCfg
from gamma_newton.sim.scene import Box, Episode, Scene, make_episode, make_scene

__all__ = ["BuiltWorld", "ROBOT_COLLISION_GROUP", "RobotLayout", "build_robot_builder", "build_world"]

ROBOT_COLLISION_GROUP = -2
"""Newton collision group of every robot shape: collides with all shapes except the robot's own."""


@dataclass
class RobotLayout:
    """Per-world absolute indices into Newton's flat joint arrays (host numpy, int32)."""

    base_q_idx: np.ndarray  # (N, 3) x, y, yaw coordinates of the D6 base joint
    base_qd_idx: np.ndarray  # (N, 3)
    arm_q_idx: np.ndarray  # (N, n_arm)
    arm_qd_idx: np.ndarray  # (N, n_arm)
    grip_q_idx: np.ndarray  # (N,)
    grip_qd_idx: np.ndarray  # (N,)
    grip_mimic_q_idx: np.ndarray  # (N, n_mimic) coordinates of the finger joints that follow the gripper joint
    obj_q_idx: np.ndarray  # (N, K) start of each object's free-joint coordinates
    obj_body_idx: np.ndarray  # (N, K)
    q_world_start: np.ndarray  # (N + 1,)
    qd_world_start: np.ndarray  # (N + 1,)
    base_body_idx: np.ndarray  # (N,)
    grasp_body_idx: np.ndarray  # (N,)
    robot_body_idx: np.ndarray  # (N, bodies per robot)
    arm_lower: np.ndarray  # (n_arm,) [rad]
    arm_upper: np.ndarray  # (n_arm,)
    camera_body_idx: dict[str, np.ndarray]  # name -> (N,)


@dataclass
class BuiltWorld:
    model: newton.Model
    layout: RobotLayout
    scenes: list[Scene]
    episodes: list[list[Episode]]
    """episodes[w][k]: the k-th pre-generated episode of world w."""


BASE_JOINT_LABEL = "base_se2"
"""Label of the D6 (x, y, yaw) joint that carries each robot's base."""


def _d6_base_joint(robot: RobotCfg) -> dict:
    cfg = newton.ModelBuilder.JointDofConfig
    velocity = newton.JointTargetMode.VELOCITY
    return dict(
        joint_type=newton.JointType.D6,
        label=BASE_JOINT_LABEL,
        linear_axes=[
            cfg(axis=(1, 0, 0), target_ke=0.0, target_kd=robot.base_drive_kd, actuator_mode=velocity),
            cfg(axis=(0, 1, 0), target_ke=0.0, target_kd=robot.base_drive_kd, actuator_mode=velocity),
        ],
        angular_axes=[
            cfg(axis=(0, 0, 1), target_ke=0.0, target_kd=robot.base_drive_kd_yaw, actuator_mode=velocity),
        ],
    )


def _suffix(label: str) -> str:
    return label.rsplit("/", 1)[-1]


def build_robot_builder(robot: RobotCfg) -> newton.ModelBuilder:
    """One robot: the USD articulation on a D6 (x, y, yaw) base joint, drives set from config."""
    path = asset_path(robot.usd)
    builder = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    builder.add_usd(
        str(path),
        xform=wp.transform((0.0, 0.0, robot.base_height), wp.quat_identity()),
        base_joint=_d6_base_joint(robot),
        load_sites=False,
        hide_collision_shapes=True,
        skip_mesh_approximation=True,
    )
    # The robot does not collide with itself: one negative collision group (collides with
    # everything but itself) replaces the per-pair filters, which SolverMuJoCo's mask compiler
    # cannot fit into 32 bits once worlds carry different object meshes.
    builder.shape_collision_group = [ROBOT_COLLISION_GROUP] * builder.shape_count
    builder.shape_collision_filter_pairs.clear()
    names = [_suffix(label) for label in builder.joint_label]
    for expected in [*robot.arm_joints, robot.gripper_joint, *robot.gripper_mimic_joints]:
        if expected not in names:
            raise ValueError(f"{path}: joint {expected!r} not found; joints in the asset: {names}")
    n_arm = len(robot.arm_joints)
    for key in ("arm_init", "arm_stiffness", "arm_damping", "arm_effort_limit"):
        if len(getattr(robot, key)) != n_arm:
            raise ValueError(f"robot.{key} has {len(getattr(robot, key))} entries, expected {n_arm} (one per arm joint)")
    position = int(newton.JointTargetMode.POSITION)
    for j, name in enumerate(robot.arm_joints):
        joint = names.index(name)
        dof = builder.joint_qd_start[joint]
        coord = builder.joint_q_start[joint]
        lo, hi = builder.joint_limit_lower[dof], builder.joint_limit_upper[dof]
        if not lo <= robot.arm_init[j] <= hi:
            raise ValueError(f"robot.arm_init[{j}]={robot.arm_init[j]} is outside {name}'s limits [{lo:.3f}, {hi:.3f}]")
        builder.joint_target_ke[dof] = robot.arm_stiffness[j]
        builder.joint_target_kd[dof] = robot.arm_damping[j]
        builder.joint_effort_limit[dof] = robot.arm_effort_limit[j]
        builder.joint_armature[dof] = robot.arm_armature
        builder.joint_target_mode[dof] = position
        builder.joint_q[coord] = robot.arm_init[j]
        builder.joint_target_q[coord] = robot.arm_init[j]
    leader = names.index(robot.gripper_joint)
    for name in [robot.gripper_joint, *robot.gripper_mimic_joints]:
        joint = names.index(name)
        dof, coord = builder.joint_qd_start[joint], builder.joint_q_start[joint]
        builder.joint_effort_limit[dof] = robot.gripper_effort_limit
        builder.joint_armature[dof] = robot.arm_armature
        builder.joint_q[coord] = robot.gripper_open
        builder.joint_target_q[coord] = robot.gripper_open
        if joint == leader:
            builder.joint_target_ke[dof] = robot.gripper_stiffness
            builder.joint_target_kd[dof] = robot.gripper_damping
            builder.joint_target_mode[dof] = position
        else:  # undriven: held at the leader's position by the mimic constraint
            builder.joint_target_ke[dof] = 0.0
            builder.joint_target_kd[dof] = 0.0
            builder.set_joint_mimic(joint, leader)
    return builder


def _object_density(mass: float, vertices: np.ndarray, indices: np.ndarray, half: tuple) -> float:
    volume = mesh_volume(vertices, indices)
    box = 8.0 * half[0] * half[1] * half[2]
    if not volume > 0.05 * box:  # open or inverted mesh: fall back to half its box
        volume = 0.5 * box
    return mass / volume


def _mesh_mass_properties(mesh: newton.Mesh, density: float) -> tuple[float, wp.vec3, wp.mat33]:
    """(mass [kg], centre of mass [m], inertia about it [kg m^2]) of a solid mesh body."""
    scratch = newton.ModelBuilder()
    body = scratch.add_body()
    scratch.add_shape_mesh(body, mesh=mesh, cfg=newton.ModelBuilder.ShapeConfig(density=density))
    return float(scratch.body_mass[body]), wp.vec3(scratch.body_com[body]), wp.mat33(scratch.body_inertia[body])


def _pose(p, q) -> wp.transform:
    return wp.transform(wp.vec3(*[float(v) for v in p]), wp.quat(*[float(v) for v in q]))


def build_world(cfg: Config, num_envs: int, device: str,
                episodes: tuple[list[Scene], list[list[Episode]]] | None = None) -> BuiltWorld:
    """Build ``num_envs`` worlds for ``cfg`` on ``device``.

    Scenes and episodes come from the generator with ``cfg.seed``, or from ``episodes`` = (scenes,
    episodes[w][k]) when given (a stored evaluation set, ``gamma_newton/eval/episodes.py``): one
    scene per world and the same number of episodes in each."""
    if num_envs < 1:
        raise ValueError(f"env.num_envs must be >= 1, got {num_envs}")
    robot_builder = build_robot_builder(cfg.robot)
    index = load_object_index()
    pool = resolve_object_pool(list(cfg.scene.objects))
    infos = {name: index[name].info for name in index}
    meshes: dict[str, newton.Mesh] = {}
    mass_props: dict[str, tuple] = {}
    for name in pool:
        vertices, indices = load_object_mesh(name)
        meshes[name] = newton.Mesh(vertices, indices)
        density = _object_density(index[name].mass, vertices, indices, infos[name].half_extents)
        mass_props[name] = _mesh_mass_properties(meshes[name], density)
    # Plain dataclass: attribute access on an OmegaConf node costs microseconds, and scene
    # generation reads the config in its inner loops.
    scene_cfg = OmegaConf.to_object(cfg.scene) if OmegaConf.is_config(cfg.scene) else cfg.scene

    if episodes is None:
        n_episodes = int(cfg.scene.episodes_per_world)
        if n_episodes < 1:
            raise ValueError(f"scene.episodes_per_world must be >= 1, got {n_episodes}")
        scenes = [make_scene(scene_cfg, infos, pool, cfg.seed, w) for w in range(num_envs)]
        episodes = [[make_episode(scene_cfg, s, infos, cfg.seed, k) for k in range(n_episodes)] for s in scenes]
    else:
        scenes, episodes = list(episodes[0]), [list(row) for row in episodes[1]]
        if len(scenes) != num_envs or len(episodes) != num_envs or len({len(row) for row in episodes}) != 1:
            raise ValueError(f"given episodes: {len(scenes)} scenes and {len(episodes)} episode lists for {num_envs} "
                             f"worlds; need one scene per world and the same number of episodes in each")
        unknown = sorted({name for sc in scenes for name in sc.object_names} - set(pool))
        if unknown:
            raise ValueError(f"the episodes use objects {unknown} outside scene.objects={list(cfg.scene.objects)}; "
                             f"use the scene config the episode set was made with")

    max_obstacles = int(cfg.scene.num_obstacles[1])
    builder = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    builder.rigid_gap = cfg.sim.contact_gap
    static_cfg = newton.ModelBuilder.ShapeConfig(gap=cfg.sim.contact_gap, mu=0.8)
    # Mass properties were computed once per mesh (above); density 0 skips recomputing them.
    object_cfg = newton.ModelBuilder.ShapeConfig(gap=cfg.sim.contact_gap, mu=0.8, density=0.0)
    for w, scene in enumerate(scenes):
        # Each world is assembled in its own builder and merged whole: a static shape added to
        # the main builder is checked against every body jointed to the world frame so far (all
        # earlier worlds' objects and robots), which made the build quadratic in the world count.
        # No register_custom_attributes here: the robot's builder brings MuJoCo's attributes
        # along (the finalized model is the same array for array), and registering them costs
        # 4 ms a world on the CPU machine, 7 % of the build.
        world = newton.ModelBuilder()
        world.rigid_gap = cfg.sim.contact_gap
        _add_world_contents(world, robot_builder, scene, episodes[w][0], mass_props, meshes,
                            object_cfg, static_cfg, max_obstacles)
        builder.begin_world(label=f"world{w}")
        builder.add_builder(world)
        builder.end_world()
    builder.add_ground_plane(cfg=static_cfg)

    layout = _layout(builder, cfg, num_envs, len(scenes[0].object_names))
    q = np.asarray(builder.joint_q, dtype=np.float64)
    for w in range(num_envs):
        q[layout.base_q_idx[w]] = episodes[w][0].robot_pose
    builder.joint_q = q.tolist()
    model = builder.finalize(device=device)
    return BuiltWorld(model=model, layout=layout, scenes=scenes, episodes=episodes)


def _add_world_contents(world: newton.ModelBuilder, robot_builder: newton.ModelBuilder, scene: Scene,
                        first: Episode, mass_props: dict[str, tuple], meshes: dict[str, newton.Mesh],
                        object_cfg, static_cfg, max_obstacles: int) -> None:
    """One world's robot, objects (at ``first``'s poses), receptacles and obstacle slots."""
    # The robot's spawn pose lives in its D6 coordinates (written below), not in a transform.
    world.add_builder(robot_builder)
    for slot, name in enumerate(scene.object_names):
        mass, com, inertia = mass_props[name]
        body = world.add_body(
            xform=_pose(first.object_poses[slot, :3], first.object_poses[slot, 3:]),
            mass=mass, com=com, inertia=inertia, lock_inertia=True, label=f"object{slot}",
        )
        world.add_shape_mesh(body, mesh=meshes[name], cfg=object_cfg, label=f"object{slot}_{name}")
    for i, box in enumerate(scene.receptacle_boxes):
        world.add_shape_box(
            -1, xform=_pose(box.center, (0.0, 0.0, math.sin(box.yaw / 2), math.cos(box.yaw / 2))),
            hx=box.half_extents[0], hy=box.half_extents[1], hz=box.half_extents[2], cfg=static_cfg,
            label=f"receptacle{i}",
        )
    # SolverMuJoCo needs the same non-mesh shapes in every world: unused obstacle slots are
    # parked as tiny boxes under the floor, where no ray and no body reaches them.
    parked = Box((0.0, 0.0, -1.0), (0.01, 0.01, 0.01), 0.0)
    slots = list(scene.obstacles) + [parked] * (max_obstacles - len(scene.obstacles))
    for i, box in enumerate(slots):
        world.add_shape_box(
            -1, xform=_pose(box.center, (0.0, 0.0, math.sin(box.yaw / 2), math.cos(box.yaw / 2))),
            hx=box.half_extents[0], hy=box.half_extents[1], hz=box.half_extents[2], cfg=static_cfg,
            label=f"obstacle{i}",
        )


def _layout(builder: newton.ModelBuilder, cfg: Config, n: int, n_slots: int) -> RobotLayout:
    robot = cfg.robot
    joint_world = np.asarray(builder.joint_world)
    joint_names = [_suffix(label) for label in builder.joint_label]
    body_world = np.asarray(builder.body_world)
    body_names = [_suffix(label) for label in builder.body_label]
    q_start = np.asarray(builder.joint_q_start)
    qd_start = np.asarray(builder.joint_qd_start)
    joint_child = np.asarray(builder.joint_child)
    joint_parent = np.asarray(builder.joint_parent)

    joints_by_key: dict[tuple[int, str], list[int]] = {}
    for j, (w, name) in enumerate(zip(joint_world.tolist(), joint_names)):
        joints_by_key.setdefault((w, name), []).append(j)
    bodies_by_key: dict[tuple[int, str], list[int]] = {}
    for b, (w, name) in enumerate(zip(body_world.tolist(), body_names)):
        bodies_by_key.setdefault((w, name), []).append(b)

    def joint_in(w: int, name: str) -> int:
        hits = joints_by_key.get((w, name), [])
        if len(hits) != 1:
            raise ValueError(f"world {w}: expected one joint {name!r}, found {len(hits)}")
        return hits[0]

    def body_in(w: int, name: str) -> int:
        hits = bodies_by_key.get((w, name), [])
        if len(hits) != 1:
            raise ValueError(f"world {w}: expected one body {name!r}, found {len(hits)} (bodies: {sorted(set(body_names))})")
        return hits[0]

    child_joints: dict[int, list[int]] = {}
    for j, parent in enumerate(joint_parent.tolist()):
        child_joints.setdefault(parent, []).append(j)
    joint_of_child = {int(c): j for j, c in enumerate(joint_child.tolist())}

    base_joint_in_world = []
    for w in range(n):
        base_body = body_in(w, robot.base_body)
        joint = joint_of_child.get(base_body)
        if joint is None or joint_parent[joint] != -1:
            raise ValueError(f"world {w}: the base body {robot.base_body!r} must hang from the world by the D6 joint")
        base_joint_in_world.append(joint)
    n_arm = len(robot.arm_joints)
    arm_j = np.array([[joint_in(w, name) for name in robot.arm_joints] for w in range(n)])
    grip_j = np.array([joint_in(w, robot.gripper_joint) for w in range(n)])
    obj_b = np.array([[body_in(w, f"object{k}") for k in range(n_slots)] for w in range(n)])
    obj_j = np.array([[joint_of_child[int(b)] for b in row] for row in obj_b])

    # World ranges in the flat arrays: worlds are added one after another, so each is contiguous.
    q_count = len(builder.joint_q)
    qd_count = len(builder.joint_qd)
    q_world_start = np.zeros(n + 1, dtype=np.int32)
    qd_world_start = np.zeros(n + 1, dtype=np.int32)
    first_joint = {}
    for j, w in enumerate(joint_world.tolist()):
        first_joint.setdefault(w, j)
    for w in range(n):
        q_world_start[w] = q_start[first_joint[w]]
        qd_world_start[w] = qd_start[first_joint[w]]
    q_world_start[n] = q_count
    qd_world_start[n] = qd_count

    robot_bodies = []
    for w in range(n):
        base_body = body_in(w, robot.base_body)
        # The robot's bodies: the base and every descendant through joints of its articulation.
        members = [base_body]
        frontier = [base_body]
        while frontier:
            parent = frontier.pop()
            for j in child_joints.get(parent, []):
                members.append(int(joint_child[j]))
                frontier.append(int(joint_child[j]))
        robot_bodies.append(sorted(members))
    base_dofs = np.array([qd_start[j] + np.arange(3) for j in base_joint_in_world], dtype=np.int32)
    base_coords = np.array([q_start[j] + np.arange(3) for j in base_joint_in_world], dtype=np.int32)
    arm_dofs0 = [qd_start[j] for j in arm_j[0]]
    lower = np.asarray(builder.joint_limit_lower, dtype=np.float32)[arm_dofs0]
    upper = np.asarray(builder.joint_limit_upper, dtype=np.float32)[arm_dofs0]
    camera_bodies = {
        name: np.array([body_in(w, cam.body) for w in range(n)], dtype=np.int32) for name, cam in robot.cameras.items()
    }
    layout = RobotLayout(
        base_q_idx=base_coords,
        base_qd_idx=base_dofs,
        arm_q_idx=q_start[arm_j].astype(np.int32),
        arm_qd_idx=qd_start[arm_j].astype(np.int32),
        grip_q_idx=q_start[grip_j].astype(np.int32),
        grip_qd_idx=qd_start[grip_j].astype(np.int32),
        grip_mimic_q_idx=np.array([[q_start[joint_in(w, name)] for name in robot.gripper_mimic_joints] for w in range(n)],
                                  dtype=np.int32).reshape(n, len(robot.gripper_mimic_joints)),
        obj_q_idx=q_start[obj_j].astype(np.int32),
        obj_body_idx=obj_b.astype(np.int32),
        q_world_start=q_world_start,
        qd_world_start=qd_world_start,
        base_body_idx=np.array([body_in(w, robot.base_body) for w in range(n)], dtype=np.int32),
        grasp_body_idx=np.array([body_in(w, robot.grasp_body) for w in range(n)], dtype=np.int32),
        robot_body_idx=np.array(robot_bodies, dtype=np.int32),
        arm_lower=lower,
        arm_upper=upper,
        camera_body_idx=camera_bodies,
    )
    assert n_arm == layout.arm_q_idx.shape[1]
    return layout
