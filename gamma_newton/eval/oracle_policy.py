"""Scripted oracle policy: drive to the best reachable ground-truth grasp of the target and grasp it.

An upper bound that shows the task and the metrics are sound: it reads privileged state (the
target's pose and its ground-truth grasps) that a learned policy never sees.

At the start of an episode (``reset``) it samples ``num_candidates`` ground-truth grasps of the
target among those whose fingers stay above the receptacle top (raised by up to ``max_lift`` where
that makes them so) and that do not approach from below (in the target's pose of that moment). For
each it places the base behind the grasp along its approach direction (a grasp from above takes the
spawn's side or one of the top's four edges, by turns), as close as the receptacle allows, and
solves two IKs from there: whole-body (base x, y, yaw + arm) and arm alone. A solution is feasible
when the IK converges, the arm alone reaches the pre-grasp pose from that base, the robot's parts
(``robot.planner.robot_boxes``: trunk and legs, the arm's column) stay clear of the receptacle's real collision
boxes at the base pose and along the drive's straight last leg to it (so the body may stand under a
table top higher than itself, between the legs), where ``robot.planner.arm_link_radius`` is set the arm's
links at the grasp and at the pre-grasp stay that far from those boxes too, and the floor rectangle (``robot.planner.footprint``) swept along
that leg misses the floor obstacles. The feasible whole-body solution of lowest cost wins, else the feasible arm-only
one (base travel, plus penalties for driving through a floor obstacle and for grasps high above the
target's middle, which tip tall objects over). Then, every step:

1. ``drive``: base velocity along the shortest path to the last leg's entry (the plan moved back
   along its heading until the base can turn on the spot clear of the top and the floor obstacles),
   then straight to the plan. The path (:mod:`gamma_newton.eval.base_planner`, planned at the reset)
   keeps the disc that the turning footprint sweeps clear of the receptacle top and the floor
   obstacles, so the base turns towards the planned heading on the way; the arm folds to
   ``robot.arm_stow`` so the gripper cannot sweep the receptacle; gripper open. A base without
   sideways motion (``robot.base_max_lat_vel`` = 0, a differential drive) heads for each waypoint
   instead (no faster than the arc its yaw rate turns on reaches the waypoint), follows the straight
   last leg's line (``steer_lookahead``) and turns to the planned heading within ``steer_distance``
   of the plan, where an error across that heading below ``steer_distance`` is left to the arm;
2. ``transit``: arm to ``transit_height`` above the pre-grasp pose, to reach over the receptacle and
   the target instead of sweeping through them. The default is 0, with the pre-grasp
   ``pregrasp_offset`` = 20 cm back. On the first 12 non-cluttered episodes that pair grasped 10,
   against 9 for 8 cm up and 12 cm back; the stalls were at tall cans, bottles and milk cartons;
3. ``pregrasp``: arm to the grasp pose backed off by ``pregrasp_offset`` along the approach axis
   (``short_pregrasp_offset`` for a plan where only that is in reach; such plans rank after all others)
   (arm-only IK for the measured base, seeded with the plan's arm solution so it stays on the
   plan's branch; the plan solves it in :data:`PREGRASP_STAGES` steps back from the grasp for the
   same reason; the joint targets integrate ``arm_gain`` of the error per step, or
   ``robot.planner.arm_gain`` where a robot sets it, which corrects base errors and PD sag, and
   move the joints together along the straight line in joint space, by at most
   ``robot.planner.arm_step`` (else ``arm_lead``) per step);
4. ``approach``: the offset shrinks to 0 along the approach axis;
5. ``call``: once within ``call_tolerance`` of the grasp (or after ``phase_timeout`` steps), the grasp
   is called (gripper action +1).

A pre-grasp or approach whose gripper stops coming closer (``stall_steps`` steps without
``stall_progress``, farther than ``stall_distance`` from its goal) has met an obstacle the plan does not
model (a table edge, a shelf board, the target's side). The episode then plans again from where the
base stands, up to ``max_replans`` times: candidates within ``replan_exclusion`` of a stalled grasp rank
after all others, the gripper first backs out along its approach axis and rises (``retreat``), and the
base waits until the arm is folded before it drives. On 8 traced misses of
the whole-set run at 6871b50 (5 approach, 3 pre-grasp stalls; one world each) this grasped 7 against 3.

The grasp is held in the target's frame, so a target that shifts is followed. Planning runs only
for the worlds that start an episode (one host sync per reset step: this is a scripted baseline,
not the training path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from omegaconf import MISSING

import numpy as np
import torch

from gamma_newton.eval.base_planner import box_distance, plan_paths, segment_hits_box
from gamma_newton.utils.quaternions import matrix_from_quat, quat_multiply, quat_rotate
from gamma_newton.utils.graphs import GraphedCall

__all__ = ["OracleArmPolicy", "OraclePolicyCfg"]

DRIVE, TRANSIT, PREGRASP, APPROACH, CALL = 0, 1, 2, 3, 4
PLAN_CHECKS = ("clear_of_top", "ik_converged", "pregrasp_reached", "off_receptacle", "footprint_off_obstacles", "entry_found",
               "arm_off_receptacle")
"""The feasibility checks of a candidate (see the module docstring), in the order they are made."""
PLAN_GRAPH_MAX_ROWS = 32768
"""Largest IK batch of a plan (worlds x candidates, padded to the next power of two) that is replayed
as a CUDA graph, so a few graphs serve every replan. A plan of every world at once (the first reset)
runs eagerly: a graph of it would cost more to capture than it saves."""
ARM_SAMPLES_PER_LINK = 8
"""Points per link (joint to joint) where the arm's tube (``robot.planner.arm_link_radius``) is checked."""
PREGRASP_STAGES = 3
"""Steps back along the approach in which the plan's pre-grasp IK is solved (10 iterations each)."""


@dataclass
class OraclePolicyCfg:
    """The scripted oracle's settings; values in ``conf/eval.yaml`` (``oracle:``)."""

    num_candidates: int = MISSING
    """Ground-truth grasps tried per episode."""
    standoff: float = MISSING
    """Least horizontal distance from the base origin to the grasp in the IK's initial guess [m]."""
    edge_margin: float = MISSING
    """The initial guess's least distance behind where the ray behind the grasp leaves the top [m]."""
    guess_step: float = MISSING
    """Spacing of the standoffs tried for the initial guess and of the poses checked along the drive's last leg [m]."""
    guess_steps: int = MISSING
    """Standoffs tried for the initial guess (the first that keeps the robot's boxes off the receptacle wins)."""
    entry_steps: int = MISSING
    """Poses tried behind the plan for the drive's last leg (its entry is the first where the base can turn)."""
    entry_clearance: float = MISSING
    """The last leg's entry, and the drive's path to it, keep the footprint's farthest point this far
    from the top and the floor obstacles [m] (the base turns there)."""
    box_margin: float = MISSING
    """Horizontal and vertical margin of the ``robot.planner.robot_boxes`` check [m]."""
    base_weight: float = MISSING
    """IK weight of the base columns: below 1 the arm does more of the motion."""
    table_clearance: float = MISSING
    """The fingers' lowest point stays this far above the receptacle top [m]."""
    max_lift: float = MISSING
    """A ground-truth grasp whose fingers would reach below the clearance by at most this is raised
    by that much instead of dropped [m] (well inside the GraspSR tolerance of the grasp it came from)."""
    max_upward: float = MISSING
    """Largest upward component of the approach axis (no grasps from below)."""
    ik_tolerance: list[float] = MISSING
    """Plan: IK converged within [m, deg]."""
    transit_height: float = MISSING
    """Height of the transit waypoint above the pre-grasp pose [m]."""
    detour_margin: float = MISSING
    """The drive's path turns at corners this far outside the disc it keeps clear [m]."""
    arm_lead: float = MISSING
    """Largest lead of an arm joint's target over its measured position [rad] (no wind-up against contacts)."""
    pregrasp_offset: float = MISSING
    """Backed-off distance along the approach axis before the final approach [m]."""
    short_pregrasp_offset: float = MISSING
    """The pre-grasp offset of a plan whose pre-grasp at ``pregrasp_offset`` is out of the arm's reach [m]."""
    approach_steps: int = MISSING
    """Policy steps of the final approach."""
    base_tolerance: list[float] = MISSING
    """Drive done within [m, deg] of the planned base pose."""
    steer_distance: float = MISSING
    """[m] a base that cannot move sideways (``robot.base_max_lat_vel`` = 0) heads for where it drives
    while farther than this from it, and turns to the planned heading there."""
    steer_lookahead: float = MISSING
    """[m] such a base steers back onto the last leg's line over this distance along it."""
    transit_tolerance: list[float] = MISSING
    """[m, deg]"""
    pregrasp_tolerance: list[float] = MISSING
    """[m, deg]"""
    call_tolerance: list[float] = MISSING
    """The grasp is called within [m, deg] of the grasp."""
    phase_timeout: list[int] = MISSING
    """Steps after which drive, transit, pregrasp and approach give up and move on."""
    max_replans: int = MISSING
    """Times an episode plans again after its arm stalled (pre-grasp or approach), away from the grasps that stalled."""
    stall_steps: int = MISSING
    """A pre-grasp or approach whose gripper has not come ``stall_progress`` closer for this many steps has stalled."""
    stall_progress: float = MISSING
    """[m] the least progress towards the phase's goal (the approach: towards the grasp) that counts."""
    stall_distance: float = MISSING
    """[m] a gripper closer than this to the phase's goal (the approach: the grasp) never counts as stalled."""
    replan_exclusion: float = MISSING
    """[m] a new plan ranks candidates within this of a stalled grasp (in the target's frame) after all others."""
    retreat: list[float] = MISSING
    """[m, m] after a stall the gripper first backs out this far along its approach axis and rises
    this much, then the arm folds (straight to the stow pose it can sweep a receptacle it is under)."""
    height_cost: float = MISSING
    """Plan cost per metre of grasp height above the target's middle (tall objects topple) [1/m]."""
    base_gain: float = MISSING
    """Base velocity per metre / radian of error [1/s]."""
    arm_gain: float = MISSING
    """Share of the IK joint step commanded per policy step (``robot.planner.arm_gain`` overrides it per robot)."""
    ik_kernel: bool = MISSING
    """Solve the planner's and the per-step IK as one Warp kernel launch per solve
    (``ArmKinematics.solve(kernel=True)``) instead of torch operators (about 2,100 per iteration)."""
    cuda_graph: bool = MISSING
    """Without ``ik_kernel``: on CUDA, replay the per-step arm IK (about 24,000 small operators) as one captured CUDA graph
    (:class:`gamma_newton.utils.graphs.GraphedCall`; eager if the capture fails or disagrees), and
    the planner's IK solves too (about 380,000 operators per plan) in plans of some of the worlds
    (replans, resets) of at most :data:`PLAN_GRAPH_MAX_ROWS` candidate rows."""


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.atan2(torch.sin(angle), torch.cos(angle))


def _rectangles_overlap(c1, h1, yaw1, c2, h2, yaw2) -> torch.Tensor:
    """Whether oriented rectangles overlap (separating axis test); centres (..., 2), half sizes (..., 2),
    yaws (...). Broadcasts."""
    axes = []
    for yaw in (yaw1, yaw2):
        c, s = torch.cos(yaw), torch.sin(yaw)
        axes.append(torch.stack([c, s], -1))
        axes.append(torch.stack([-s, c], -1))
    d = c2 - c1
    a1x, a1y, a2x, a2y = axes
    separated = torch.zeros(torch.broadcast_shapes(d.shape[:-1], yaw1.shape, yaw2.shape), dtype=torch.bool, device=d.device)
    for axis in axes:
        r1 = h1[..., 0] * (a1x * axis).sum(-1).abs() + h1[..., 1] * (a1y * axis).sum(-1).abs()
        r2 = h2[..., 0] * (a2x * axis).sum(-1).abs() + h2[..., 1] * (a2y * axis).sum(-1).abs()
        separated |= (d * axis).sum(-1).abs() > r1 + r2
    return ~separated


class OracleArmPolicy:
    """The scripted oracle for a :class:`GammaEnv` (see the module docstring). ``policy(obs, env)``."""

    def __init__(self, env, cfg: OraclePolicyCfg, seed: int = 0):
        from gamma_newton.sim.kinematics import ArmKinematics

        self.cfg = cfg
        self.env = env
        sim = env.sim
        d = self.device = env.device
        n = self.num_envs = env.num_envs
        self.kin = env.lift.kinematics if env.lift is not None else ArmKinematics.from_model(sim.model, sim.world.layout, env.cfg.robot, d)
        self.arm_ik = GraphedCall(self._solve_arm, "oracle arm IK", enabled=bool(cfg.cuda_graph) and not cfg.ik_kernel)
        """The per-step arm IK (:meth:`_solve_arm`): one kernel launch with ``ik_kernel``, else replayed as a
        CUDA graph on CUDA when ``cuda_graph`` is set."""
        self._plan_solvers: dict[tuple, GraphedCall] = {}
        """The planner's IK solves as CUDA graphs, one per (solve settings, padded rows): :meth:`_plan_solve`."""
        gt = env.ground_truth.torch_views()
        self._gt_position = gt["position"]
        self._gt_quat = gt["quat_xyzw"]
        self._gt_start = gt["type_start"].long()
        self._slot_type = gt["slot_type"].long()
        scenes = sim.world.scenes
        self._top_height = torch.tensor([s.top_height for s in scenes], device=d)
        self._top_center = torch.zeros((n, 2), device=d)  # receptacles are centred at the origin
        self._top_half = torch.tensor([s.top_half_extents for s in scenes], device=d)
        self._top_yaw = torch.tensor([s.receptacle_yaw for s in scenes], device=d)
        self._receptacle = torch.tensor([[(b.center[0], b.center[1], b.half_extents[0], b.half_extents[1], b.yaw,
                                           b.center[2] - b.half_extents[2], b.center[2] + b.half_extents[2])
                                          for b in s.receptacle_boxes] for s in scenes], device=d)
        """(N, B, 7) the receptacle's collision boxes: centre x, y, half sizes x, y, yaw, bottom, top."""
        self.planner = env.cfg.robot.planner
        """The robot's ``footprint`` and ``robot_boxes`` (``robot.planner``)."""
        self._robot_boxes = torch.tensor(list(map(list, self.planner.robot_boxes)), device=d)
        radius = self.planner.arm_link_radius
        self._arm_link_radius = None if radius is None else float(radius)
        gain = self.planner.arm_gain
        self._arm_gain = float(cfg.arm_gain if gain is None else gain)
        """The share of the IK's joint error integrated per step: ``robot.planner.arm_gain``, else ``arm_gain``."""
        swing = self.planner.approach_swing
        self._approach_swing = None if swing is None else float(swing)
        """``robot.planner.approach_swing``: the largest joint change [rad] from the plan's pre-grasp to its grasp (None: any)."""
        height = self.planner.transit_height
        self._transit_height = float(cfg.transit_height if height is None else height)
        """[m] The transit waypoint above the pre-grasp: ``robot.planner.transit_height``, else ``transit_height``."""
        step = self.planner.arm_step
        self._arm_step = float(cfg.arm_lead if step is None else step)
        """The largest target change per step [rad], along the joint-space line: ``robot.planner.arm_step``, else ``arm_lead``."""
        self._finger_depth = float(env.cfg.robot.gripper_geometry.finger_depth)
        k = max([len(s.obstacles) for s in scenes] + [1])
        obstacles = np.zeros((n, k, 5), dtype=np.float32)
        obstacles[:, :, 2:4] = -1.0  # padding: negative half sizes never overlap
        for w, s in enumerate(scenes):
            for i, b in enumerate(s.obstacles):
                obstacles[w, i] = (b.center[0], b.center[1], b.half_extents[0], b.half_extents[1], b.yaw)
        self._obstacles = torch.as_tensor(obstacles, device=d)
        geo = env.cfg.robot.gripper_geometry
        self._finger_reach = (float(geo.tip_to_grasp), float(geo.finger_width) / 2,
                              float(geo.max_opening) / 2 + float(geo.finger_thickness))
        self._arm_init = torch.tensor(list(env.cfg.robot.arm_init), device=d)
        self._arm_stow = torch.tensor(list(env.cfg.robot.arm_stow), device=d)
        self._generator = torch.Generator(device=d).manual_seed(int(seed))
        self._phase_timeout = torch.tensor(list(self.cfg.phase_timeout), dtype=torch.long, device=d)
        self.phase = torch.zeros(n, dtype=torch.long, device=d)
        self.phase_steps = torch.zeros(n, dtype=torch.long, device=d)
        self.grasp_local = torch.zeros((n, 7), device=d)
        self.grasp_local[:, 6] = 1.0
        self.base_goal = torch.zeros((n, 3), device=d)
        self.pregrasp_offset = torch.full((n,), float(cfg.pregrasp_offset), device=d)
        """(N,) the plan's pre-grasp offset: ``pregrasp_offset``, or ``short_pregrasp_offset`` where only that is reachable."""
        self.base_entry = torch.zeros((n, 2), device=d)
        """(N, 2) where the drive's last leg starts: the plan moved back along its heading until the
        floor footprint is off the top (the plan itself where it already is)."""
        self._entered = torch.zeros(n, dtype=torch.bool, device=d)
        """(N,) the base reached the entry at the planned heading: it drives straight to the plan."""
        self.arm_plan = self._arm_init.expand(n, -1).clone()
        """(N, n_arm) the plan's arm solution at the grasp: where the IK seed of the approach ends, which
        keeps the arm on the plan's branch (a seed at the current joints can end on a joint limit)."""
        self.pregrasp_arm_plan = self._arm_init.expand(n, -1).clone()
        """(N, n_arm) the plan's arm solution at the pre-grasp (IK from ``arm_plan``): the IK seed up to
        the pre-grasp, where the approach's seed starts."""
        self._boxes = torch.cat([self._obstacles, torch.cat([self._top_center, self._top_half, self._top_yaw[:, None]], -1)[:, None]], 1)
        """(N, K + 1, 5) what the drive's path keeps clear: the floor obstacles and the receptacle top
        [centre x, y, half x, half y, yaw]; padding has negative half sizes."""
        path_nodes = 2 + 8 * self._boxes.shape[1]
        self.path = torch.zeros((n, path_nodes, 2), device=d)
        """(N, P, 2) the drive's waypoints to the entry (planned at the reset; the entry last, then repeated)."""
        self.path_length = torch.ones(n, dtype=torch.long, device=d)
        self.path_index = torch.zeros(n, dtype=torch.long, device=d)
        """(N,) the waypoint each world heads for."""
        self.path_found = torch.zeros(n, dtype=torch.bool, device=d)
        """(N,) whether the planner found a path (else the base heads straight for the entry)."""
        self._hold_yaw = torch.zeros(n, dtype=torch.bool, device=d)
        """(N,) the start is closer to an obstacle than the turning disc: no turning until the first
        waypoint is reached."""
        self.feasible = torch.zeros(n, dtype=torch.bool, device=d)
        """Whether the last plan of each world found a feasible candidate (diagnostics)."""
        self.timed_out = torch.zeros(n, dtype=torch.long, device=d)
        """(N,) bit p set when phase p (DRIVE .. APPROACH) timed out this episode (diagnostics)."""
        self.plan_checks = {name: torch.zeros(n, device=d) for name in PLAN_CHECKS}
        """Per check of the last plan, (N,) the share of the candidates that passed it (diagnostics)."""
        self.replans = torch.zeros(n, dtype=torch.long, device=d)
        """(N,) how often this episode planned again after a stall."""
        self._stalled_grasps = torch.full((n, max(int(cfg.max_replans), 1), 3), 1e3, device=d)
        """(N, R, 3) the grasps (positions in the target's frame) this episode stalled at; 1e3 m: none."""
        self._closest = torch.full((n,), float("inf"), device=d)
        """(N,) the gripper's closest distance to its phase's goal so far (the approach: to the grasp) [m]."""
        self._since_progress = torch.zeros(n, dtype=torch.long, device=d)
        """(N,) steps since the gripper last came ``stall_progress`` closer."""
        self._retreat_goal = torch.zeros((n, 7), device=d)
        """(N, 7) after a stall: the grasp-frame pose the gripper backs out to before the arm folds."""
        self._retreating = torch.zeros(n, dtype=torch.bool, device=d)
        """(N,) the gripper is backing out to ``_retreat_goal`` (the drive waits)."""
        self._stalled = torch.zeros(n, dtype=torch.bool, device=d)
        """(N,) the arm stalled on the last step: the next call plans again (up to ``max_replans``)."""

    # ---------------------------------------------------------------------------------- #
    def _target_pose(self, worlds: torch.Tensor) -> torch.Tensor:
        sim = self.env.sim
        return sim.object_poses()[worlds, sim.target_slot.long()[worlds]]

    def _to_world(self, worlds: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
        """(W, C, 7) object-frame grasps ``local`` of the targets of ``worlds`` in the world frame."""
        pose = self._target_pose(worlds)[:, None].expand(-1, local.shape[1], 7)
        return torch.cat([pose[..., :3] + quat_rotate(pose[..., 3:], local[..., :3]),
                          quat_multiply(pose[..., 3:], local[..., 3:])], -1)

    def _finger_deficit(self, worlds: torch.Tensor, world: torch.Tensor) -> torch.Tensor:
        """(W, C) how far [m] the grasp's lowest finger point is below ``table_clearance`` above the
        receptacle top (negative: clear by that much)."""
        axes = matrix_from_quat(world[..., 3:])  # columns: approach x, closing y, z
        approach, closing, normal = axes[..., :, 0], axes[..., :, 1], axes[..., :, 2]
        tip, half_width, half_span = self._finger_reach
        lowest = (world[..., 2] + tip * approach[..., 2] - half_width * normal[..., 2].abs()
                  - half_span * closing[..., 2].abs())
        return self._top_height[worlds, None] + self.cfg.table_clearance - lowest

    def _clear_of_top(self, worlds: torch.Tensor, world: torch.Tensor) -> torch.Tensor:
        """(W, C) bool: the grasp's fingers stay ``table_clearance`` above the receptacle top and it
        does not approach from below (``max_upward``)."""
        approach_z = matrix_from_quat(world[..., 3:])[..., 2, 0]
        return (self._finger_deficit(worlds, world) <= 0.0) & (approach_z <= self.cfg.max_upward)

    def _candidates(self, worlds: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(W, C, 7) random ground-truth grasps of the targets of ``worlds`` in the object frame and
        the same in the world frame.

        They are drawn (with repetition) among the target's grasps that are clear of the receptacle
        top in its current pose (all of them where none is): a low object has few such grasps, and
        a uniform draw of ``num_candidates`` often missed them all (11 of the first 100
        non-cluttered worlds). A grasp whose fingers reach at most ``max_lift`` below the clearance
        counts as clear once raised by that much (world z; the target's frame follows): a toppled
        teddy has no stored grasp clear of the top, since its ground truth was annotated upright."""
        c = self.cfg.num_candidates
        t = self._slot_type[worlds, self.env.sim.target_slot.long()[worlds]]
        start, end = self._gt_start[t], self._gt_start[t + 1]
        count = end - start
        slots = torch.arange(int(count.max()), device=self.device)
        every = (start[:, None] + slots[None]).clamp(max=(end - 1)[:, None])  # (W, M): each target's grasps
        exists = slots[None] < count[:, None]
        every_local = torch.cat([self._gt_position[every], self._gt_quat[every]], -1)
        every_world = self._to_world(worlds, every_local)
        lift = self._finger_deficit(worlds, every_world).clamp(min=0.0)
        lift = torch.where(lift > 0.0, lift + 1e-4, lift)  # rounding: a raised grasp passes _clear_of_top
        liftable = lift <= self.cfg.max_lift
        lift = torch.where(liftable, lift, torch.zeros_like(lift))
        every_world = torch.cat([every_world[..., :2], every_world[..., 2:3] + lift[..., None], every_world[..., 3:]], -1)
        up = torch.zeros_like(every_world[..., :3])
        up[..., 2] = lift
        pose = self._target_pose(worlds)[:, None].expand(-1, up.shape[1], 7)
        inverse = torch.cat([-pose[..., 3:6], pose[..., 6:7]], -1)
        every_local = torch.cat([every_local[..., :3] + quat_rotate(inverse, up), every_local[..., 3:]], -1)
        clear = self._clear_of_top(worlds, every_world) & exists
        weight = torch.where(clear.any(1, keepdim=True), clear, exists).float()
        pick = torch.multinomial(weight, c, replacement=True, generator=self._generator)[..., None].expand(-1, -1, 7)
        return torch.gather(every_local, 1, pick), torch.gather(every_world, 1, pick)

    def _top_exit_distance(self, worlds: torch.Tensor, point: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        """(W, C) distance [m] from ``point`` (W, C, 2) along unit ``direction`` (W, C, 2) to where the
        ray leaves the receptacle top of its world (0 outside it)."""
        local_p = self._in_top_frame(worlds, point)
        local_d = self._in_top_frame(worlds, direction, translate=False)
        half = self._top_half[worlds, None]
        safe = torch.where(local_d.abs() > 1e-6, local_d, torch.full_like(local_d, 1e-6))
        t = (torch.sign(safe) * half - local_p) / safe  # per axis: where the ray crosses that axis' far side
        inside = (local_p.abs() <= half).all(-1)
        return torch.where(inside, t.min(-1).values.clamp(min=0.0), torch.zeros_like(t[..., 0]))

    def _hits_receptacle(self, worlds: torch.Tensor, base: torch.Tensor, back: torch.Tensor | None = None) -> torch.Tensor:
        """(W, ...) bool: at base poses ``base`` (W, ..., 3), one of the robot's boxes (``robot_boxes``)
        overlaps one of the receptacle's collision boxes of its world, in the floor plane and in
        height, both with ``box_margin``. So the trunk and legs may stand under a table top that is
        higher than they are, between its legs, while the arm's column may not. With ``back`` (W, ...)
        [m], the boxes are swept straight back along the heading by that much: the check covers the
        whole straight leg from ``back`` behind the pose to the pose (one rectangle per box)."""
        m = self.cfg.box_margin
        parts = self._robot_boxes  # (P, 5): front, rear, half width, bottom, top
        rec = self._receptacle[worlds]  # (W, B, 7)
        rec = rec.view(rec.shape[0], *([1] * (base.dim() - 2)), 1, rec.shape[1], 7)  # (W, ..., 1, B, 7)
        b = base[..., None, None, :]  # (W, ..., 1, 1, 3)
        heading = torch.stack([torch.cos(b[..., 2]), torch.sin(b[..., 2])], -1)
        front, rear, half_width, bottom, top = parts.unbind(-1)
        sweep = torch.zeros_like(b[..., 0]) if back is None else back[..., None, None]  # (W, ..., 1, 1)
        centre = b[..., :2] + ((0.5 * (front - rear))[:, None] - 0.5 * sweep)[..., None] * heading  # (W, ..., P, 1, 2)
        half = torch.stack([(0.5 * (front + rear) + m)[:, None] + 0.5 * sweep,
                            (half_width + m)[:, None] + 0.0 * sweep], -1)  # (W, ..., P, 1, 2)
        flat = _rectangles_overlap(centre, half, b[..., 2], rec[..., :2], rec[..., 2:4], rec[..., 4])
        tall = (rec[..., 5] < top[:, None] + m) & (rec[..., 6] > bottom[:, None] - m)  # (W, ..., P, B)
        return (flat & tall).flatten(-2).any(-1)

    def _arm_hits_receptacle(self, worlds: torch.Tensor, base: torch.Tensor, arm: torch.Tensor) -> torch.Tensor:
        """(W, C) bool: with the base at ``base`` (W, C, 3) and the arm at ``arm`` (W, C, n_arm), a
        point of the arm's links (:data:`ARM_SAMPLES_PER_LINK` per link, those farther than
        ``finger_depth`` from the grasp point) lies within ``robot.planner.arm_link_radius`` of one of
        the receptacle's collision boxes of its world."""
        w_count, c = base.shape[:2]
        r = self._arm_link_radius
        points = self.kin.chain_points(base.reshape(-1, 3), arm.reshape(w_count * c, -1)).view(w_count, c, -1, 3)
        t = torch.arange(ARM_SAMPLES_PER_LINK, device=self.device, dtype=points.dtype) / ARM_SAMPLES_PER_LINK
        start, end = points[:, :, :-1, None], points[:, :, 1:, None]
        samples = (start + t[:, None] * (end - start)).flatten(2, 3)  # (W, C, P, 3)
        fingers = (samples - points[:, :, -1:]).norm(dim=-1) <= self._finger_depth
        rec = self._receptacle[worlds][:, None, None]  # (W, 1, 1, B, 7)
        rel = samples[..., None, :2] - rec[..., :2]
        cos, sin = torch.cos(rec[..., 4]), torch.sin(rec[..., 4])
        local_x = (cos * rel[..., 0] + sin * rel[..., 1]).abs()
        local_y = (-sin * rel[..., 0] + cos * rel[..., 1]).abs()
        z = samples[..., None, 2]
        inside = ((local_x <= rec[..., 2] + r) & (local_y <= rec[..., 3] + r)
                  & (z >= rec[..., 5] - r) & (z <= rec[..., 6] + r))  # (W, C, P, B)
        return (inside.any(-1) & ~fingers).any(-1)

    def _on_branch(self, pre_arm: torch.Tensor, arm: torch.Tensor) -> torch.Tensor:
        """(...) bool: the pre-grasp joints ``pre_arm`` (..., n_arm) lie within ``robot.planner.approach_swing``
        of the grasp joints ``arm``, joint by joint (all True where it is null). A redundant arm's pre-grasp
        IK can end on another branch (on 6 Fetch episodes traced, the pan 1.7 rad and the rolls 1.5 rad
        away): the approach, its seed blending from one to the other, then swung the arm across next to
        the target, and stalled."""
        if self._approach_swing is None:
            return torch.ones(pre_arm.shape[:-1], dtype=torch.bool, device=pre_arm.device)
        return (pre_arm - arm).abs().amax(-1) <= self._approach_swing

    def _top_distance(self, worlds: torch.Tensor, point: torch.Tensor) -> torch.Tensor:
        """(W, ...) distance [m] of points (W, ..., 2) from the receptacle top's rectangle (0 inside)."""
        half = self._top_half[worlds].view(-1, *[1] * (point.dim() - 2), 2)
        return (self._in_top_frame(worlds, point).abs() - half).clamp(min=0.0).norm(dim=-1)

    def _in_top_frame(self, worlds: torch.Tensor, vector: torch.Tensor, translate: bool = True) -> torch.Tensor:
        """(W, ..., 2) points (or, without ``translate``, directions) (W, ..., 2) in the frame of the
        receptacle top of their world (x, y along its half extents)."""
        extra = [1] * (vector.dim() - 2)
        yaw = self._top_yaw[worlds].view(-1, *extra)
        c, s = torch.cos(yaw), torch.sin(yaw)
        rel = vector - self._top_center[worlds].view(-1, *extra, 2) if translate else vector
        return torch.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], -1)

    def _edge_directions(self, worlds: torch.Tensor) -> torch.Tensor:
        """(W, 4, 2) unit horizontal directions that cross each of the receptacle top's four edges
        from outside towards its middle."""
        yaw = self._top_yaw[worlds]
        c, s = torch.cos(yaw), torch.sin(yaw)
        ex, ey = torch.stack([c, s], -1), torch.stack([-s, c], -1)
        return torch.stack([ex, -ex, ey, -ey], 1)

    def _plan(self, worlds: torch.Tensor) -> None:
        cfg = self.cfg
        sim = self.env.sim
        local, world = self._candidates(worlds)
        w_count, c = local.shape[:2]
        # Replans (a few worlds) replay their IK as graphs; a plan of every world at once (the first
        # reset) runs eagerly: capturing it would cost several times the one plan it serves.
        graph_rows = PLAN_GRAPH_MAX_ROWS if w_count < self.num_envs else 0
        approach = matrix_from_quat(world[..., 3:])[..., :, 0]
        ok = self._clear_of_top(worlds, world)

        # Base guess: behind the grasp along its horizontal approach. A grasp from above leaves the
        # side free: the candidates take turns at coming from the spawn and across each of the top's
        # four edges (a target near one edge is out of reach from the others).
        base_now = sim.base_pose()[worlds]
        flat = approach[..., :2]
        to_goal = sim.p_goal[worlds, :2] - base_now[:, :2]
        to_goal = to_goal / to_goal.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        sides = torch.cat([to_goal[:, None], self._edge_directions(worlds)], 1)  # (W, 5, 2)
        free = sides[:, torch.arange(c, device=self.device) % sides.shape[1]]
        length = flat.norm(dim=-1, keepdim=True)
        direction = torch.where(length > 0.3, flat / length.clamp_min(1e-6), free)
        # The guess stands back from where the ray behind the grasp leaves the top, by the least of
        # guess_steps (from edge_margin on) that keeps the robot's boxes off the receptacle's.
        exit_distance = self._top_exit_distance(worlds, world[..., :2], -direction)
        steps = cfg.edge_margin + cfg.guess_step * torch.arange(cfg.guess_steps, device=self.device)
        standoffs = (exit_distance[..., None] + steps).clamp(min=cfg.standoff)  # (W, C, K)
        yaw = torch.atan2(direction[..., 1], direction[..., 0])
        trial = torch.cat([world[..., None, :2] - standoffs[..., None] * direction[..., None, :],
                           yaw[..., None, None].expand(-1, -1, cfg.guess_steps, 1)], -1)
        first_clear = self._hits_receptacle(worlds, trial).float().argmin(-1)  # the first False (0 when none)
        guess = torch.gather(trial, 2, first_clear[..., None, None].expand(-1, -1, 1, 3))[:, :, 0]

        # Two solutions per candidate: whole-body IK from the guess, and the arm alone at the guess
        # (the whole-body IK often pulls the base in over the receptacle).
        flat_n = w_count * c
        arm0 = self._arm_init.expand(flat_n, -1)
        base_a, arm_a, pos_a, ang_a = self._plan_solve(world.reshape(flat_n, 7), guess.reshape(flat_n, 3), arm0,
                                                       move_base=True, iterations=60, base_weight=cfg.base_weight,
                                                       graph_max_rows=graph_rows)
        base_b, arm_b, pos_b, ang_b = self._plan_solve(world.reshape(flat_n, 7), guess.reshape(flat_n, 3), arm0,
                                                       move_base=False, iterations=60, graph_max_rows=graph_rows)
        c2 = 2 * c
        base = torch.cat([base_a.view(w_count, c, 3), base_b.view(w_count, c, 3)], 1)
        arm = torch.cat([arm_a.view(w_count, c, -1), arm_b.view(w_count, c, -1)], 1)
        pos_err = torch.cat([pos_a.view(w_count, c), pos_b.view(w_count, c)], 1)
        ang_err = torch.cat([ang_a.view(w_count, c), ang_b.view(w_count, c)], 1)
        local, world, approach, ok = (torch.cat([x, x], 1) for x in (local, world, approach, ok))
        converged = (pos_err < cfg.ik_tolerance[0]) & (ang_err < math.radians(cfg.ik_tolerance[1]))

        # The last leg of the drive: straight along the planned heading, from the entry (the nearest
        # pose behind the plan where the base can turn on the spot: its footprint's farthest point
        # entry_clearance off the top and off every floor obstacle) to the plan.
        # No pose on it may touch the receptacle or a floor obstacle: both checks sweep the boxes
        # along the leg (one rectangle per box and leg, not one per pose). Where the entry was only
        # the footprint off the top, 8 of the first 100 episodes with a feasible plan stalled in the
        # drive, the base turning at the entry with its 0.7 m rear over the top (50904f4).
        heading = torch.stack([torch.cos(base[..., 2]), torch.sin(base[..., 2])], -1)
        backs = cfg.guess_step * torch.arange(cfg.entry_steps, device=self.device)  # (J,)
        leg = base[..., None, :2] - backs[:, None] * heading[..., None, :]  # (W, C2, J, 2)
        front, rear, half_width = self.planner.footprint
        turning = math.hypot(max(front, rear), half_width) + cfg.entry_clearance
        obs = self._obstacles[worlds]  # (W, K, 5)
        obstacle_clearance = box_distance(leg[..., None, :], obs[:, None, None]).min(-1).values
        outside = (self._top_distance(worlds, leg) > turning) & (obstacle_clearance > turning)
        entry_index = outside.float().argmax(-1)  # the first True
        has_entry = outside.any(-1)
        back = backs[entry_index]  # (W, C2) the leg's length
        hits_receptacle = self._hits_receptacle(worlds, base, back)
        entry = torch.gather(leg, 2, entry_index[..., None, None].expand(-1, -1, 1, 2))[:, :, 0]

        centre = base[..., :2] + (0.5 * (front - rear - back))[..., None] * heading  # the footprint swept along the leg
        half = torch.stack([0.5 * (front + rear + back), torch.full_like(back, half_width)], -1)
        hits_obstacle = _rectangles_overlap(centre[:, :, None], half[:, :, None], base[:, :, None, 2],
                                            obs[:, None, :, :2], obs[:, None, :, 2:4], obs[:, None, :, 4]).any(-1)
        # The pre-grasp pose must be reachable by the arm alone from the planned base: the approach
        # starts there. A grasp whose IK converges with the arm stretched out may have its pre-grasp,
        # pregrasp_offset farther back, out of reach, and the arm then stalls short of it.
        # Where it is out of reach, the shorter short_pregrasp_offset is tried (a grasp from above at
        # the height of a counter leaves the Z1's wrist at its limit, 20 cm higher it cannot point down).
        flat_n = w_count * c2
        reached, pre_arms = [], []
        # Each is solved in PREGRASP_STAGES steps back along the approach, each seeded with the last:
        # in one step, a redundant arm (Fetch's 7 joints) often ended on another branch (its rolls
        # turned by 1.5 rad), and the approach then swung its joints across.
        for offset in (cfg.pregrasp_offset, cfg.short_pregrasp_offset):
            pre_arm = arm.reshape(flat_n, -1)
            for stage in range(1, PREGRASP_STAGES + 1):
                back = offset * stage / PREGRASP_STAGES
                pre = torch.cat([world[..., :3] - back * approach, world[..., 3:]], -1)
                _, pre_arm, pre_pos, pre_ang = self._plan_solve(pre.reshape(flat_n, 7), base.reshape(flat_n, 3), pre_arm,
                                                                move_base=False, iterations=30 // PREGRASP_STAGES,
                                                                graph_max_rows=graph_rows)
            reached.append(((pre_pos < cfg.ik_tolerance[0]) & (pre_ang < math.radians(cfg.ik_tolerance[1]))
                            & self._on_branch(pre_arm, arm.reshape(flat_n, -1))).view(w_count, c2))
            pre_arms.append(pre_arm.view(w_count, c2, -1))
        pre_reached = reached[0] | reached[1]
        long_pre = reached[0] | ~reached[1]
        pre_offset = torch.where(long_pre, cfg.pregrasp_offset, cfg.short_pregrasp_offset)
        # An arm that reaches in low (Fetch's, from a shoulder below many tops) can lay its wrist on
        # the receptacle's edge with the fingers clear of the top: its links are checked too.
        pre_arm = torch.where(long_pre[..., None], pre_arms[0], pre_arms[1])
        arm_clear = (torch.ones_like(ok) if self._arm_link_radius is None else
                     ~self._arm_hits_receptacle(worlds, base, arm) & ~self._arm_hits_receptacle(worlds, base, pre_arm))
        feasible = ok & converged & pre_reached & ~hits_receptacle & ~hits_obstacle & has_entry & arm_clear
        checks = {"clear_of_top": ok, "ik_converged": converged, "pregrasp_reached": pre_reached,
                  "off_receptacle": ~hits_receptacle, "footprint_off_obstacles": ~hits_obstacle, "entry_found": has_entry,
                  "arm_off_receptacle": arm_clear}
        for name, passed in checks.items():
            self.plan_checks[name][worlds] = passed.float().mean(1)
        travel = (base[..., :2] - base_now[:, None, :2]).norm(dim=-1) + 0.3 * _wrap(base[..., 2] - base_now[:, None, 2]).abs()
        # A straight drive through a floor obstacle (inflated by the footprint) is penalised: the
        # drive only detours around the receptacle.
        start = base_now[:, None, None, :2].expand(-1, c2, obs.shape[1], 2)
        end = base[:, :, None, :2].expand(-1, -1, obs.shape[1], 2)
        yaw_o = obs[:, None, :, 4]
        co, so = torch.cos(yaw_o), torch.sin(yaw_o)
        rel_a, rel_b = start - obs[:, None, :, :2], end - obs[:, None, :, :2]
        in_box = lambda r: torch.stack([co * r[..., 0] + so * r[..., 1], -so * r[..., 0] + co * r[..., 1]], -1)  # noqa: E731
        inflated = obs[:, None, :, 2:4] + self.planner.footprint[2]
        blocked = (segment_hits_box(in_box(rel_a), in_box(rel_b), inflated) & (obs[:, None, :, 2] > 0)).any(-1)
        travel = travel + 5.0 * blocked.float()
        # Grasps far above the target's middle tip tall objects over on contact: prefer low ones.
        travel = travel + cfg.height_cost * (world[..., 2] - sim.p_goal[worlds, None, 2]).clamp(min=0.0)
        # The arm-only solutions rank after every feasible whole-body one: they stretch the arm (the
        # guess stands back as far as the receptacle needs), and on the first 100 non-cluttered
        # episodes, chosen on travel alone, 11 of them missed that the plain plan had grasped.
        travel = travel + 10.0 * (torch.arange(c2, device=self.device) >= c).float()
        # A plan that needs the short pre-grasp ranks after every one that does not: it changes only
        # the episodes that had no feasible plan with pregrasp_offset.
        travel = travel + 20.0 * (pre_offset < cfg.pregrasp_offset).float()
        # After a stall, the grasps near one that stalled rank after every other feasible one: the
        # same grasp from about the same base meets the same obstacle (a table edge, a shelf board).
        near_stalled = (local[:, :, None, :3] - self._stalled_grasps[worlds][:, None]).norm(dim=-1).min(-1).values
        travel = travel + 100.0 * (near_stalled < cfg.replan_exclusion).float()
        # Infeasible candidates rank after every feasible one, by how far they miss.
        cost = torch.where(feasible, travel, 1e3 + pos_err * 100 + ang_err + (~ok).float() * 1e3)
        best = cost.argmin(dim=1)
        rows = torch.arange(w_count, device=self.device)
        self.grasp_local[worlds] = local[rows, best]
        self.base_goal[worlds] = base[rows, best]
        self.base_entry[worlds] = entry[rows, best]
        self.arm_plan[worlds] = arm[rows, best]
        self.pregrasp_arm_plan[worlds] = pre_arm[rows, best]
        self.pregrasp_offset[worlds] = pre_offset[rows, best]
        self.feasible[worlds] = feasible[rows, best]
        # The drive to the entry: a disc of the turning radius among the top and the floor obstacles.
        path, length, found, start_clear = plan_paths(base_now[:, :2], entry[rows, best], self._boxes[worlds],
                                                      turning, cfg.detour_margin)
        self.path[worlds] = path
        self.path_length[worlds] = length
        self.path_found[worlds] = found
        self._hold_yaw[worlds] = ~start_clear

    def _footprint_hits_top(self, worlds: torch.Tensor, base: torch.Tensor) -> torch.Tensor:
        """(W, ...) bool: the floor footprint (``footprint``) at base poses (W, ..., 3) overlaps the
        receptacle top's rectangle of its world."""
        front, rear, half_width = self.planner.footprint
        heading = torch.stack([torch.cos(base[..., 2]), torch.sin(base[..., 2])], -1)
        centre = base[..., :2] + 0.5 * (front - rear) * heading
        half = torch.tensor([(front + rear) / 2, half_width], device=self.device)
        extra = [1] * (base.dim() - 2)
        return _rectangles_overlap(centre, half, base[..., 2], self._top_center[worlds].view(-1, *extra, 2),
                                   self._top_half[worlds].view(-1, *extra, 2), self._top_yaw[worlds].view(-1, *extra))

    def reset(self, mask: torch.Tensor) -> None:
        """Plan for the worlds where ``mask`` (N,) is set (they start a new episode)."""
        worlds = torch.nonzero(mask).squeeze(1)
        if worlds.numel() == 0:
            return
        self.replans[worlds] = 0
        self._retreating[worlds] = False
        self._stalled_grasps[worlds] = 1e3
        self.timed_out[worlds] = 0
        self._start_plan(worlds)

    def _start_plan(self, worlds: torch.Tensor) -> None:
        """Plan for ``worlds`` (W,) from where they stand and start the drive."""
        self._plan(worlds)
        self.phase[worlds] = DRIVE
        self.phase_steps[worlds] = 0
        self.path_index[worlds] = 0
        self._entered[worlds] = False
        self._closest[worlds] = float("inf")
        self._since_progress[worlds] = 0
        self._stalled[worlds] = False

    def _replan_stalled(self) -> None:
        """Plan again for the worlds whose arm stalled on the last step, away from the grasp that
        stalled (one host sync per step; this is a scripted baseline, not the training path)."""
        worlds = torch.nonzero(self._stalled).squeeze(1)
        if worlds.numel() == 0:
            return
        slot = self.replans[worlds].clamp(max=self._stalled_grasps.shape[1] - 1)
        self._stalled_grasps[worlds, slot] = self.grasp_local[worlds, :3]
        self.replans[worlds] += 1
        gripper = self.env.gripper.pose[worlds]
        back, up = (float(v) for v in self.cfg.retreat)
        approach = matrix_from_quat(gripper[:, 3:])[..., :, 0]
        lift = torch.zeros_like(approach)
        lift[:, 2] = up
        self._retreat_goal[worlds] = torch.cat([gripper[:, :3] - back * approach + lift, gripper[:, 3:]], -1)
        self._retreating[worlds] = True
        self._start_plan(worlds)

    def episode_info(self) -> dict[str, torch.Tensor]:
        """Per-world diagnostics of the episode in progress, recorded by the eval runner as it ends:
        ``oracle_feasible`` (its plan found a feasible candidate) and ``oracle_timeouts`` (bit p: phase
        p timed out; 1 drive, 2 transit, 4 pregrasp, 8 approach) and ``oracle_plan_<check>``, the
        share of the plan's candidate solutions (two per candidate) that passed each of :data:`PLAN_CHECKS`,
        ``oracle_path_found`` (the drive's planner found a path to the entry) and ``oracle_replans``
        (plans made again after a stall; the other values are the last plan's)."""
        return {"oracle_feasible": self.feasible, "oracle_timeouts": self.timed_out, "oracle_path_found": self.path_found,
                "oracle_replans": self.replans,
                **{f"oracle_plan_{name}": share for name, share in self.plan_checks.items()}}

    # ---------------------------------------------------------------------------------- #
    def _waypoint(self, base: torch.Tensor) -> torch.Tensor:
        """(N, 2) where the base heads now: the next waypoint of the planned path, then, once at the
        entry at the planned heading, the plan itself (that last leg, which may pass under a table
        top, was checked by the plan)."""
        rows = torch.arange(self.num_envs, device=self.device)
        last = self.path_length - 1
        at_waypoint = (base[:, :2] - self.path[rows, self.path_index]).norm(dim=-1) < 0.1
        self.path_index = torch.where(at_waypoint & (self.path_index < last), self.path_index + 1, self.path_index)
        self._hold_yaw &= ~at_waypoint  # the first leg is done (also where it ends at the entry)
        self._entered |= ((base[:, :2] - self.base_entry).norm(dim=-1) < 0.05) & (
            _wrap(self.base_goal[:, 2] - base[:, 2]).abs() < math.radians(10.0))
        return torch.where(self._entered[:, None], self.base_goal[:, :2], self.path[rows, self.path_index])

    def _plan_solve(self, target: torch.Tensor, base: torch.Tensor, arm: torch.Tensor, *, move_base: bool,
                    iterations: int, base_weight: float = 1.0, graph_max_rows: int = PLAN_GRAPH_MAX_ROWS
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``kin.solve`` of the planner: target (M, 7), base (M, 3), arm (M, n_arm) -> base (M, 3), arm
        (M, n_arm), position error (M,) [m], angle error (M,) [rad].

        With ``ik_kernel``, one kernel launch. Else on CUDA with ``cuda_graph``, where M padded to the next power of two is at most
        ``graph_max_rows``, the rows are padded with copies of the first (the solve is row by row, so
        they change no other row) and the solve is replayed as the CUDA graph of its settings and
        padded size. A replan of a few worlds then costs a few graph launches instead of one launch per
        operator (about 2,100 per iteration). Each graph keeps its own memory pool for the policy's
        life; at most one per solve setting and power of two up to the cap. After one capture fails,
        every plan runs eagerly and unpadded."""
        def solve(t, b, a):
            return self.kin.solve(t, b, a, move_base=move_base, iterations=iterations, base_weight=base_weight,
                                  kernel=bool(self.cfg.ik_kernel))

        if self.cfg.ik_kernel:
            return solve(target, base, arm)
        rows = target.shape[0]
        padded = 1 << max(rows - 1, 0).bit_length()
        if (not self.cfg.cuda_graph or not target.is_cuda or rows == 0 or padded > graph_max_rows
                or any(c.failure is not None for c in self._plan_solvers.values())):
            return solve(target, base, arm)
        key = (move_base, iterations, float(base_weight), padded)
        call = self._plan_solvers.get(key)
        if call is None:
            name = f"oracle plan IK ({'whole body' if move_base else 'arm'}, {iterations} iterations, {padded} rows)"
            call = self._plan_solvers[key] = GraphedCall(solve, name)
        inputs = [x if padded == rows else torch.cat([x, x[:1].expand(padded - rows, -1)]) for x in (target, base, arm)]
        return tuple(o[:rows] for o in call(*inputs))

    def _solve_arm(self, target: torch.Tensor, base: torch.Tensor, arm_seed: torch.Tensor) -> torch.Tensor:
        """(N, n_arm) arm-only IK towards the grasp-frame pose ``target`` (N, 7) from ``arm_seed``, the base fixed."""
        return self.kin.solve(target, base, arm_seed, move_base=False, iterations=10, kernel=bool(self.cfg.ik_kernel))[1]

    def _arm_targets(self, target: torch.Tensor, base: torch.Tensor, arm_q: torch.Tensor, arm_target: torch.Tensor,
                     scale: float, seed: torch.Tensor) -> torch.Tensor:
        """(N, n_arm) arm actions towards the grasp-frame pose ``target`` (IK from ``seed``, the plan's
        joints for this phase)."""
        cfg = self.cfg
        q_des = self.arm_ik(target, base, seed)
        # The target integrates the joint error (it absorbs the PD's sag under gravity) but never
        # leads the measured joint by more than arm_lead, so a blocked arm does not push ever harder.
        # An increment larger than robot.planner.arm_step (else arm_lead) is scaled down as a whole,
        # and so is a step over the action's range: the joints move together along the straight line
        # in joint space. Clipped joint by joint, the short ones arrived first: Spot's wrist pitched
        # down at the start of its 2.2 rad swing out of the stow pose, and the gripper struck the
        # receptacle's edge or the target.
        increment = self._arm_gain * (q_des - arm_q)
        increment = increment * (self._arm_step / increment.abs().amax(-1, keepdim=True).clamp_min(self._arm_step))
        wanted = arm_target + increment
        wanted = torch.minimum(torch.maximum(wanted, arm_q - cfg.arm_lead), arm_q + cfg.arm_lead)
        step = (wanted - arm_target) / scale
        return step / step.abs().amax(-1, keepdim=True).clamp_min(1.0)

    def __call__(self, obs, env) -> torch.Tensor:
        cfg = self.cfg
        sim = env.sim
        if cfg.max_replans > 0:
            self._replan_stalled()
        n = self.num_envs
        robot = env.cfg.robot
        all_worlds = torch.arange(n, device=self.device)
        pose = self._target_pose(all_worlds)
        grasp = torch.cat([pose[:, :3] + quat_rotate(pose[:, 3:], self.grasp_local[:, :3]),
                           quat_multiply(pose[:, 3:], self.grasp_local[:, 3:])], -1)
        approach = matrix_from_quat(grasp[:, 3:])[..., :, 0]
        base, arm_q = sim.base_pose(), sim.arm_q()
        gripper = env.gripper.pose
        up = torch.tensor([0.0, 0.0, 1.0], device=self.device)

        def arm_goal(phase, steps):
            """Grasp-frame goal of each world's phase (N, 7)."""
            progress = (steps.float() / cfg.approach_steps).clamp(max=1.0)
            offset = torch.where(phase == APPROACH, self.pregrasp_offset * (1.0 - progress),
                                 torch.where(phase >= CALL, torch.zeros_like(progress), self.pregrasp_offset))
            p = grasp[:, :3] - offset[:, None] * approach
            p = p + torch.where((phase <= TRANSIT)[:, None], self._transit_height * up, torch.zeros_like(up))
            return torch.cat([p, grasp[:, 3:]], -1), progress

        # Phase transitions on the state before this step's action.
        base_err = self.base_goal - base
        differential = float(robot.base_max_lat_vel) == 0.0
        goal_c, goal_s = torch.cos(self.base_goal[:, 2]), torch.sin(self.base_goal[:, 2])
        base_along = goal_c * base_err[:, 0] + goal_s * base_err[:, 1]
        base_across = -goal_s * base_err[:, 0] + goal_c * base_err[:, 1]
        # A base without sideways motion that turned to the planned heading within steer_distance of
        # the plan cannot remove the error across that heading: it counts as there with that error
        # below steer_distance (the arm's IK, from the measured base, takes it up).
        if differential:
            in_place = (base_along.abs() < cfg.base_tolerance[0]) & (base_across.abs() < cfg.steer_distance)
        else:
            in_place = base_err[:, :2].norm(dim=-1) < cfg.base_tolerance[0]
        at_base = in_place & (_wrap(base_err[:, 2]).abs() < math.radians(cfg.base_tolerance[1]))
        goal, progress = arm_goal(self.phase, self.phase_steps)
        pos_err = (goal[:, :3] - gripper[:, :3]).norm(dim=-1)
        ang_err = self.kin.angle_between(goal[:, 3:], gripper[:, 3:], symmetric=True)
        near = lambda tol: (pos_err < tol[0]) & (ang_err < math.radians(tol[1]))  # noqa: E731
        stowed = (arm_q - self._arm_stow).abs().max(dim=-1).values < 0.1
        # The grasp is called as soon as the gripper is within call_tolerance of the grasp itself (not
        # of the moving approach goal): the last millimetres only push the target.
        to_grasp = (grasp[:, :3] - gripper[:, :3]).norm(dim=-1)
        at_grasp = (to_grasp < cfg.call_tolerance[0]) & (
            self.kin.angle_between(grasp[:, 3:], gripper[:, 3:], symmetric=True) < math.radians(cfg.call_tolerance[1]))
        reached = torch.stack([at_base & stowed, near(cfg.transit_tolerance), near(cfg.pregrasp_tolerance),
                               at_grasp | ((progress >= 1.0) & near(cfg.call_tolerance)), torch.zeros_like(at_base)], 1)
        limit = self._phase_timeout[self.phase.clamp(max=APPROACH)]
        done = reached[all_worlds, self.phase]
        timeout = (self.phase_steps >= limit) & (self.phase < CALL) & ~done
        self.timed_out |= torch.where(timeout, torch.bitwise_left_shift(torch.ones_like(self.phase), self.phase), 0)
        # Stalls: a pre-grasp or approach whose gripper stopped coming closer (its goal's distance;
        # the approach: the grasp's, as its goal moves) while still far from it. The arm is then
        # blocked (a table edge, a shelf board, the target's side): the next step plans again.
        track = torch.where(self.phase == APPROACH, to_grasp, pos_err)
        closer = track < self._closest - cfg.stall_progress
        self._closest = torch.where(closer, track, self._closest)
        self._since_progress = torch.where(closer, torch.zeros_like(self._since_progress), self._since_progress + 1)
        self._stalled = (((self.phase == PREGRASP) | (self.phase == APPROACH)) & (self._since_progress >= cfg.stall_steps)
                         & (track > cfg.stall_distance) & (self.replans < cfg.max_replans) & ~done)
        advance = done | timeout
        self.phase = torch.where(advance, self.phase + 1, self.phase)
        self.phase_steps = torch.where(advance, torch.zeros_like(self.phase_steps), self.phase_steps + 1)
        self._closest = torch.where(advance, torch.full_like(self._closest, float("inf")), self._closest)
        self._since_progress = torch.where(advance, torch.zeros_like(self._since_progress), self._since_progress)

        # Base: towards the waypoint while driving, then hold the plan; body-frame command.
        aim = torch.where((self.phase == DRIVE)[:, None], self._waypoint(base), self.base_goal[:, :2])
        err_xy = aim - base[:, :2]
        # The base turns to the planned heading on the way (the path keeps its turning disc clear),
        # except on a first leg that leaves an obstacle closer than that disc.
        yaw_err = torch.where((self.phase == DRIVE) & self._hold_yaw, torch.zeros_like(base[:, 2]),
                              _wrap(self.base_goal[:, 2] - base[:, 2]))
        if differential:
            # No sideways motion: head for the waypoint (backing up to one close behind), and on the
            # last leg (which lies along the planned heading) follow the line through the plan along
            # that heading, steering back onto it over steer_lookahead; at the plan, turn to its heading.
            goal_yaw = self.base_goal[:, 2]
            distance = err_xy.norm(dim=-1)
            bearing = torch.atan2(err_xy[:, 1], err_xy[:, 0])
            behind = (_wrap(bearing - base[:, 2]).abs() > 0.5 * math.pi) & (distance < 2.0 * cfg.steer_distance + 0.2)
            to_waypoint = _wrap(bearing + torch.where(behind, math.pi, 0.0) - base[:, 2])
            along = err_xy[:, 0] * torch.cos(goal_yaw) + err_xy[:, 1] * torch.sin(goal_yaw)
            across = -err_xy[:, 0] * torch.sin(goal_yaw) + err_xy[:, 1] * torch.cos(goal_yaw)
            on_line = _wrap(goal_yaw + torch.sign(along) * torch.atan2(across, torch.full_like(across, cfg.steer_lookahead))
                            - base[:, 2])
            to_heading = _wrap(goal_yaw - base[:, 2])
            last_leg = self._entered | (self.phase != DRIVE)
            yaw_err = torch.where(last_leg, torch.where(along.abs() > cfg.steer_distance, on_line, to_heading),
                                  torch.where(distance > cfg.steer_distance, to_waypoint, to_heading))
        c, s = torch.cos(base[:, 2]), torch.sin(base[:, 2])
        lin = torch.stack([c * err_xy[:, 0] + s * err_xy[:, 1], -s * err_xy[:, 0] + c * err_xy[:, 1]], -1)
        lin = lin * cfg.base_gain / float(robot.base_max_lin_vel)
        if differential:
            lin = torch.stack([lin[:, 0], torch.zeros_like(lin[:, 1])], -1)  # it has no sideways speed to share with
        lin = lin / lin.norm(dim=-1, keepdim=True).clamp_min(1.0)  # keep the direction when saturating
        yaw_rate = (cfg.base_gain * yaw_err / float(robot.base_max_yaw_rate)).clamp(-1.0, 1.0)
        if differential:
            # Heading for a waypoint at distance d and heading error alpha, a yaw rate omega keeps on
            # the arc through it only up to the forward speed omega d / (2 |sin alpha|): faster, the
            # base circles the waypoint (Fetch went round one for hundreds of steps).
            sin_alpha = torch.sin(to_waypoint).abs()
            arc_speed = (yaw_rate.abs() * float(robot.base_max_yaw_rate) * distance / (2.0 * sin_alpha.clamp_min(1e-3))
                         / float(robot.base_max_lin_vel))
            cap = torch.where(~last_leg & (distance > cfg.steer_distance) & (sin_alpha > 1e-3), arc_speed,
                              torch.full_like(arc_speed, 1.0))
            lin = torch.stack([torch.maximum(torch.minimum(lin[:, 0], cap), -cap), lin[:, 1]], -1)
        # After a stall the arm is out over the receptacle: the base waits until it is folded.
        retreat_pos = (self._retreat_goal[:, :3] - gripper[:, :3]).norm(dim=-1)
        retreat_ang = self.kin.angle_between(self._retreat_goal[:, 3:], gripper[:, 3:], symmetric=True)
        backed_out = (retreat_pos < cfg.transit_tolerance[0]) & (retreat_ang < math.radians(cfg.transit_tolerance[1]))
        self._retreating &= (self.phase == DRIVE) & ~backed_out & (self.phase_steps < self._phase_timeout[TRANSIT])
        wait = ((self.phase == DRIVE) & (self.replans > 0) & ~stowed)
        lin = torch.where(wait[:, None], torch.zeros_like(lin), lin)
        yaw_rate = torch.where(wait, torch.zeros_like(yaw_rate), yaw_rate)

        # Arm: folding while driving, then IK towards the phase's goal.
        goal, progress = arm_goal(self.phase, self.phase_steps)
        scale = float(robot.arm_action_scale)
        # The IK starts from the plan's joints at the pre-grasp up to it, and then from a blend that
        # reaches the plan's joints at the grasp: a redundant arm (Fetch's 7 joints) then keeps the
        # plan's branch instead of swinging its elbow over to another one next to the target.
        blend = torch.where(self.phase == APPROACH, progress, (self.phase > APPROACH).float())[:, None]
        seed = self.pregrasp_arm_plan + blend * (self.arm_plan - self.pregrasp_arm_plan)
        # A retreating world (always driving) backs out by the same IK, from its measured joints.
        retreating = self._retreating[:, None]
        goal = torch.where(retreating, self._retreat_goal, goal)
        seed = torch.where(retreating, arm_q, seed)
        arm = self._arm_targets(goal, base, arm_q, sim.arm_target(), scale, seed)
        stow = ((self._arm_stow - sim.arm_target()) / scale).clamp(-1.0, 1.0)
        arm = torch.where(((self.phase == DRIVE) & ~self._retreating)[:, None], stow, arm)
        ones = torch.ones(n, device=self.device)
        gripper_action = torch.where(self.phase == CALL, ones, -ones)
        return torch.cat([lin, yaw_rate[:, None], arm, gripper_action[:, None]], -1)
