"""The scripted oracle's plan geometry on hand-made cases (no env, CPU, fast): the robot's boxes
against a receptacle's real collision boxes, the top's edge directions, the distance to the top."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf

from conftest import compose
from gamma_newton.eval.oracle_policy import OracleArmPolicy, OraclePolicyCfg
from gamma_newton.sim.scene import _receptacle_boxes

# Receptacle tops of 1.0 x 0.6 m centred at the origin, unrotated, of each kind and two heights.
SX, SY = 1.0, 0.6
CASES = [("table", 0.9), ("table", 0.5), ("counter", 0.9), ("shelf", 0.9)]


def _policy(cases=CASES) -> OracleArmPolicy:
    """An oracle with only the plan geometry set up: one world per (kind, height) case."""
    composed = compose(["device=cpu"], config_name="eval")
    cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(OraclePolicyCfg), composed.oracle))
    policy = OracleArmPolicy.__new__(OracleArmPolicy)
    policy.cfg, policy.device, policy.planner = cfg, "cpu", composed.robot.planner
    boxes = [_receptacle_boxes(kind, SX, SY, h, 0.0) for kind, h in cases]
    policy._receptacle = torch.tensor([[(b.center[0], b.center[1], b.half_extents[0], b.half_extents[1], b.yaw,
                                         b.center[2] - b.half_extents[2], b.center[2] + b.half_extents[2])
                                        for b in world] for world in boxes])
    policy._robot_boxes = torch.tensor(list(map(list, policy.planner.robot_boxes)))
    n = len(cases)
    policy._top_center = torch.zeros((n, 2))
    policy._top_half = torch.tensor([[SX / 2, SY / 2]] * n)
    policy._top_yaw = torch.zeros(n)
    return policy


def _hits(policy, poses) -> list[list[bool]]:
    """Per case (world), per pose (x, y, yaw): whether the robot's boxes touch the receptacle."""
    n = policy._receptacle.shape[0]
    base = torch.tensor(poses, dtype=torch.float32)[None].expand(n, -1, -1)
    return policy._hits_receptacle(torch.arange(n), base).tolist()


def test_the_robot_boxes_match_the_b1z1_collision_shapes():
    """The configured boxes cover the b1z1's collision shapes at the standing pose with the arm
    stowed (docs/ASSETS.md; measured with newton.eval_fk): trunk and legs x -0.669..0.416,
    |y| <= 0.234, z 0.033..0.540; the stowed arm x 0.012..0.402, y -0.036..0.100, from z 0.552."""
    body, arm = _policy()._robot_boxes.tolist()
    assert body[0] >= 0.416 and body[1] >= 0.669 and body[2] >= 0.234 and body[3] <= 0.033 and body[4] >= 0.540
    assert arm[0] >= 0.402 and arm[1] >= -0.012 and arm[2] >= 0.100 and arm[3] <= 0.552 and arm[4] >= 1.12
    assert body[4] <= arm[3]  # the two boxes stack: nothing of the robot is left out between them


# 0.5 m in front of the long edge (y = -0.3), facing it 29 deg off its normal: the body's front
# corner (with the margin) reaches 2.5 cm under the top, while the arm column's stays 5 cm short of it.
# The floor footprint rule (``robot.planner.footprint``, the top as a box down to the floor) rejects this pose.
DIAGONAL = (0.0, -SY / 2 - 0.5, math.pi / 2 - 0.5)


def test_the_body_may_stand_under_a_high_table_top_but_not_under_a_low_one_or_a_solid_receptacle():
    policy = _policy()
    clear = (0.0, -SY / 2 - 0.6, math.pi / 2)  # the whole robot in front of the edge
    arm_under = (0.0, -SY / 2 - 0.40, math.pi / 2)  # head-on: the arm column (with the margin) 4 cm under the top
    high_table, low_table, counter, shelf = _hits(policy, [DIAGONAL, clear, arm_under])
    assert high_table == [False, False, True]  # underside 0.86 m, above the trunk (0.545 + margin)
    assert low_table == [True, False, True]  # underside 0.46 m, lower than the trunk's top
    assert counter == [True, False, True]  # solid below the top
    assert shelf == [True, False, True]  # its middle board is at the body's height
    old_rule = policy._footprint_hits_top(torch.arange(4), torch.tensor([[DIAGONAL]]).expand(4, 1, 3))
    assert old_rule.all()


def test_a_footprint_over_a_table_leg_fails_and_one_between_the_legs_passes():
    policy = _policy([("table", 0.9)])
    # The diagonal pose moved 0.478 m along the edge puts the body's front corner on the leg at
    # (0.46, -0.26) (legs stand 4 cm in from the top's corners, 5 cm square); 0.07 m farther it is past it.
    on_leg = (0.478, DIAGONAL[1], DIAGONAL[2])
    past_leg = (0.55, DIAGONAL[1], DIAGONAL[2])
    assert _hits(policy, [DIAGONAL, on_leg, past_leg]) == [[False, True, False]]


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_edge_directions_follow_the_top(yaw):
    policy = _policy([("table", 0.9)])
    policy._top_yaw = torch.tensor([yaw])
    c, s = math.cos(yaw), math.sin(yaw)
    world = lambda x, y: (c * x - s * y, s * x + c * y)  # noqa: E731
    directions = policy._edge_directions(torch.tensor([0]))[0]
    expected = torch.tensor([world(1, 0), world(-1, 0), world(0, 1), world(0, -1)])
    assert torch.allclose(directions, expected, atol=1e-6)


def test_boxes_swept_along_the_leg_match_the_poses_along_it():
    """``_hits_receptacle`` with ``back`` (the drive's last leg, the boxes swept back along the
    heading) is the union of the poses along the leg, here sampled every 5 mm."""
    policy = _policy()
    n = len(CASES)
    gen = torch.Generator().manual_seed(0)
    count = 64
    angle = torch.rand(count, generator=gen) * 2 * math.pi
    radius = 0.7 + 0.8 * torch.rand(count, generator=gen)
    yaw = angle + math.pi + (torch.rand(count, generator=gen) - 0.5)  # roughly facing the top
    poses = torch.stack([radius * torch.cos(angle), radius * torch.sin(angle), yaw], -1)
    back = 0.8 * torch.rand(count, generator=gen)
    worlds = torch.arange(n)
    swept = policy._hits_receptacle(worlds, poses[None].expand(n, -1, -1), back[None].expand(n, -1))
    samples = torch.linspace(0.0, 1.0, 161)
    heading = torch.stack([torch.cos(yaw), torch.sin(yaw)], -1)
    along = poses[:, None, :2] - (samples[None, :, None] * back[:, None, None]) * heading[:, None]
    leg = torch.cat([along, yaw[:, None, None].expand(-1, samples.numel(), 1)], -1)
    sampled = policy._hits_receptacle(worlds, leg[None].expand(n, -1, -1, -1)).any(-1)
    assert torch.equal(swept, sampled)
    assert 0 < int(swept.sum()) < swept.numel()  # both outcomes occur
    assert torch.equal(policy._hits_receptacle(worlds, poses[None].expand(n, -1, -1), torch.zeros(n, count)),
                       policy._hits_receptacle(worlds, poses[None].expand(n, -1, -1)))


def test_distance_to_the_top():
    """``_top_distance`` (where the drive's last leg may start: the base turns there) on a rotated top."""
    policy = _policy([("table", 0.9)])
    yaw = 0.4
    policy._top_yaw = torch.tensor([yaw])
    c, s = math.cos(yaw), math.sin(yaw)
    world = lambda x, y: (c * x - s * y, s * x + c * y)  # noqa: E731
    points = torch.tensor([[world(0.1, 0.1), world(SX / 2 + 0.3, 0.0), world(SX / 2 + 0.3, -(SY / 2 + 0.4))]])
    assert torch.allclose(policy._top_distance(torch.tensor([0]), points), torch.tensor([[0.0, 0.3, 0.5]]), atol=1e-5)


class _PolylineKinematics:
    """Stands in for ArmKinematics: the "arm" argument already holds the chain's points (M x 3, flat)."""

    @staticmethod
    def chain_points(base: torch.Tensor, arm: torch.Tensor) -> torch.Tensor:
        return arm.view(arm.shape[0], -1, 3)


def test_arm_links_near_the_receptacle_fail_and_the_fingers_alone_may_reach_the_top():
    """``robot.planner.arm_link_radius``: a link through the table top, or within the radius above
    it, fails; one higher passes; the last ``finger_depth`` before the grasp point is not checked."""
    policy = _policy([("table", 0.9)])
    policy.kin, policy._arm_link_radius, policy._finger_depth = _PolylineKinematics(), 0.06, 0.06

    def arm_at(heights, last_x=0.25) -> torch.Tensor:  # an arm over the top's middle, shoulder to grasp point
        xs = [-0.45, -0.25, -0.05, 0.15, last_x]
        return torch.tensor([[x, 0.0, z] for x, z in zip(xs, heights)]).view(1, 1, -1)

    cases = {  # (heights of the 5 points, x of the grasp point): hits
        "through the top slab": (([0.88] * 5, 0.25), True),
        "3 cm above the top (inside the radius)": (([0.93] * 5, 0.25), True),
        "10 cm above the top": (([1.0] * 5, 0.25), False),
        "only the fingers (the last 6 cm, pointing down) near the top": (([1.0, 1.0, 1.0, 1.0, 0.92], 0.15), False),
        "the wrist down at the top": (([1.0, 1.0, 1.0, 0.92, 0.92], 0.25), True),
    }
    for name, ((heights, last_x), expected) in cases.items():
        arm = arm_at(heights, last_x)
        hit = policy._arm_hits_receptacle(torch.tensor([0]), torch.zeros((1, 1, 3)), arm)
        assert hit.shape == (1, 1) and bool(hit[0, 0]) is expected, name
    far = arm_at([0.88] * 5) + torch.tensor([3.0, 0.0, 0.0]).repeat(5)  # the same arm 3 m away in x
    assert not bool(policy._arm_hits_receptacle(torch.tensor([0]), torch.zeros((1, 1, 3)), far)[0, 0])


def test_arm_targets_move_the_joints_together_and_lead_them_by_at_most_arm_lead():
    """``_arm_targets``: far from the IK's joints the step is the joint error scaled as a whole (the
    joints move along the straight line in joint space, none clipped alone); near them it integrates
    ``arm_gain`` of the error; a target never leads its joint by more than ``arm_lead``."""
    policy = _policy()
    policy._arm_gain, policy._arm_step = 0.5, policy.cfg.arm_lead
    lead, scale = policy.cfg.arm_lead, 0.05
    arm_q = torch.zeros((2, 4))
    q_des = torch.tensor([[2.0, -1.0, 0.2, 0.0],  # a long swing: 2 rad on the first joint
                          [0.02, -0.01, 0.0, 0.004]])  # close: inside arm_lead
    policy.arm_ik = lambda target, base, seed: q_des  # noqa: E731 (stands in for the IK)
    action = policy._arm_targets(None, None, arm_q, arm_q.clone(), scale, None)
    error = q_des - arm_q
    far = action[0] / action[0].abs().max()
    assert torch.allclose(far, error[0] / error[0].abs().max(), atol=1e-6)  # along the error, not clipped per joint
    assert action.abs().max() <= 1.0 + 1e-6
    assert torch.allclose(action[1], policy._arm_gain * error[1] / scale, atol=1e-6)
    leading = arm_q + torch.tensor([0.14, 0.0, 0.0, 0.0])  # the first target already 0.14 rad ahead
    step = policy._arm_targets(None, None, arm_q, leading, scale, None)[0]
    assert float(leading[0, 0] + step[0] * scale) <= lead + 1e-6
    policy._arm_step = 0.03  # robot.planner.arm_step: a slower swing, along the same line
    slow = policy._arm_targets(None, None, arm_q, arm_q.clone(), scale, None)[0]
    assert torch.allclose(slow, far * 0.03 / scale, atol=1e-6)


def test_a_pregrasp_on_another_branch_of_the_arm_is_out_of_reach():
    """``robot.planner.approach_swing``: a pre-grasp IK whose joints lie farther than it from the grasp's,
    joint by joint, fails; null (b1z1's, spot's) checks nothing. Fetch sets it."""
    policy = OracleArmPolicy.__new__(OracleArmPolicy)
    grasp = torch.zeros((3, 7))
    pre = grasp.clone()
    pre[1, 3] = 0.3   # the elbow 0.3 rad back: the same branch
    pre[2, 0] = -1.7  # the pan across: another branch
    policy._approach_swing = None
    assert policy._on_branch(pre, grasp).tolist() == [True, True, True]
    policy._approach_swing = 0.5
    assert policy._on_branch(pre, grasp).tolist() == [True, True, False]
    assert compose(["device=cpu", "robot=fetch"], config_name="eval").robot.planner.approach_swing == 0.5
    assert compose(["device=cpu"], config_name="eval").robot.planner.approach_swing is None


def test_a_robot_sets_its_own_transit_height_over_the_oracles():
    """``robot.planner.transit_height`` (Fetch and Spot 0.2 m) replaces ``oracle.transit_height``; null keeps it."""
    for robot, expected in (("fetch", 0.2), ("spot", 0.2), ("b1z1", None)):
        composed = compose(["device=cpu", f"robot={robot}", "oracle.transit_height=0.05"], config_name="eval")
        assert composed.robot.planner.transit_height == expected
        height = composed.robot.planner.transit_height
        assert (composed.oracle.transit_height if height is None else height) == (0.05 if expected is None else expected)
