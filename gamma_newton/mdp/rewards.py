"""Reward terms (paper Sec. V-B) as named, registered functions, and their validated composition.

Each term is ``term(ctx, **params) -> (N,)`` on a :class:`RewardContext` of the step, unweighted;
``conf/reward/*.yaml`` lists the terms with a ``weight`` and ``params``. :func:`make_reward`
checks names and parameters when the env is built, so a typo fails at start, naming the problem
and the known options.

Paper terms:
- ``o2g`` = (1 - sigma) r_go + sigma r_gg, sigma = 1 / (1 + exp(0.5 - t / t_max)), with
  r_go = sum of valid fused scores(t) - (t - 1) and r_gg = D_gg(t - 1) - D_gg(t);
- ``success``: 1 when the grasp is called with the end-effector within ``radius`` (``task.success_radius``, 0.15 m) of the
  target (weight +10);
- ``slack``: 1 per step (weight -1e-2);
- ``force``: the robot's contact-force magnitude [N] (weight -1e-4);
- ``reach``: ReachMM's progress, the decrease of the end-effector-to-target distance [m].

``o2g``'s parameters default to the paper's form; ``gg_scale`` and ``sigma_horizon`` (not in the
paper) scale r_gg and set the policy steps over which sigma moves (t_max of the formula).

Not in the paper:
- ``grasp_success``: 1 when the grasp is called with the gripper within ``distance`` [m] and
  ``angle_deg`` of a valid fused grasp (a position *and* orientation test, as GraspSR is; the
  paper's ``success`` pays for any orientation within 15 cm of the target).
- ``ground_truth_grasp``: 1 when the grasp is called with the gripper within GraspSR's tolerances
  (``task.grasp_sr_tolerance``, 10 cm and 10 deg) of a ground-truth grasp of the target: the
  benchmark's own success, read from the simulator's grasp annotation. The policy never observes the
  ground truth (its observations are unchanged); the reward alone uses it, as a simulator's privileged
  success signal, so the policy is paid for calling where its fused grasps are right, not only where
  they are. ``grasp_success`` pays for any valid fused grasp, whatever its precision
  (docs/RESULTS.md: GraspSR moves with the fused set's precision at the call).
- ``failed_call``: the discounted count of the policy steps left in the episode,
  sum_{k=0}^{t_max - t - 1} discount^k, when the grasp is called with the end-effector farther than
  ``radius`` from the target (0 otherwise). With the slack's weight (-1e-2) a missed call pays the
  slack of the steps it skips, valued as PPO values returns (``discount`` = the PPO gamma), so ending
  an episode early neither saves nor costs return: only the dense o2g (or reach) term and the +10
  of a success tell the policies apart. Without the term PPO learns to call at once (the call ends the
  episode, and one step of slack is the cheapest return there is): a 1024-world H100 run went from a
  mean episode length of 2.2 to 1.02 steps in 33 iterations. With the undiscounted count
  (``discount: 1``) a missed call at the start costs -10 now against about -1 of discounted slack for
  going on, so PPO learns never to call: success fell from 0.016 to 0 in a 264-iteration H100 run
  (docs/RESULTS.md). The paper trains in Habitat 2.0, whose pick task does not end the episode on a
  missed grasp.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass
from typing import Callable

import torch

__all__ = ["REWARD_TERMS", "TERM_PARTS", "RewardContext", "Reward", "make_reward", "o2g_parts", "o2g_sigma",
           "gripper_grasp_reward", "graspability_reward", "grasp_success",
           "ground_truth_grasp"]


@dataclass
class RewardContext:
    """What the reward terms of one step may read; all tensors (N,) on the env's device."""

    episode_step: torch.Tensor
    """Policy steps since the episode began (t)."""
    max_episode_steps: int
    """t_max [policy steps]."""
    score_sum: torch.Tensor
    """Sum of the valid fused grasp scores after this step's fusion."""
    prev_score_sum: torch.Tensor
    """The same one step earlier (0 at an episode's start)."""
    gripper_distance: torch.Tensor
    """D_gg of this step; +inf where no valid fused grasp exists."""
    prev_gripper_distance: torch.Tensor
    """D_gg one step earlier; +inf at an episode's start."""
    grasp_called: torch.Tensor
    """bool: the policy called the grasp this step (ends the episode)."""
    ee_target_distance: torch.Tensor
    """Distance from the end-effector (grasp point) to p_goal [m]."""
    prev_ee_target_distance: torch.Tensor
    """The same one step earlier."""
    contact_force: torch.Tensor
    """Magnitude of the robot's summed contact force [N]."""
    fused_match: Callable[[float, float], torch.Tensor] | None = None
    """``fused_match(distance_m, angle_rad)`` -> (N,) bool: the gripper lies within both of a valid
    fused grasp, in the worlds that call the grasp this step (False elsewhere). None: no fusion."""
    ground_truth_match: torch.Tensor | None = None
    """(N,) bool: the gripper lies within GraspSR's tolerances (``task.grasp_sr_tolerance``) of one of
    the target's ground-truth grasps, in the worlds that call the grasp this step (False elsewhere):
    GraspSR itself. None where the env has no ground truth."""


def o2g_sigma(episode_step: torch.Tensor, max_episode_steps: int) -> torch.Tensor:
    """sigma = 1 / (1 + exp(0.5 - t / t_max)): the weight moves from r_go toward r_gg over an episode
    (t and t_max in policy steps)."""
    return torch.sigmoid(episode_step.float() / float(max_episode_steps) - 0.5)


def graspability_reward(score_sum: torch.Tensor, prev_score_sum: torch.Tensor) -> torch.Tensor:
    """r_go: the change of the valid fused scores' sum."""
    return score_sum - prev_score_sum


def gripper_grasp_reward(gripper_distance: torch.Tensor, prev_gripper_distance: torch.Tensor) -> torch.Tensor:
    """r_gg = D_gg(t - 1) - D_gg(t); 0 where either is undefined (no valid fused grasp)."""
    defined = torch.isfinite(gripper_distance) & torch.isfinite(prev_gripper_distance)
    return torch.where(defined, prev_gripper_distance - gripper_distance, torch.zeros_like(gripper_distance))


def o2g_parts(ctx: RewardContext, gg_scale: float = 1.0, sigma_horizon: int | None = None) -> dict[str, torch.Tensor]:
    """The two halves of the o2g reward, (N,) each: ``r_go`` = (1 - sigma) r_go and ``r_gg`` =
    sigma gg_scale r_gg (logged apart, to see which of them a policy earns). ``sigma_horizon`` is the
    t_max of sigma [policy steps]; None = the episode's length, as in the paper."""
    horizon = ctx.max_episode_steps if sigma_horizon is None else int(sigma_horizon)
    sigma = o2g_sigma(ctx.episode_step, horizon)
    return {"r_go": (1.0 - sigma) * graspability_reward(ctx.score_sum, ctx.prev_score_sum),
            "r_gg": sigma * float(gg_scale) * gripper_grasp_reward(ctx.gripper_distance, ctx.prev_gripper_distance)}


def o2g(ctx: RewardContext, gg_scale: float = 1.0, sigma_horizon: int | None = None) -> torch.Tensor:
    parts = o2g_parts(ctx, gg_scale, sigma_horizon)
    return parts["r_go"] + parts["r_gg"]


def success(ctx: RewardContext, radius: float) -> torch.Tensor:
    return (ctx.grasp_called & (ctx.ee_target_distance < radius)).float()


def grasp_success(ctx: RewardContext, distance: float = 0.10, angle_deg: float = 10.0) -> torch.Tensor:
    if ctx.fused_match is None:
        return torch.zeros_like(ctx.score_sum)
    return (ctx.grasp_called & ctx.fused_match(float(distance), math.radians(float(angle_deg)))).float()


def ground_truth_grasp(ctx: RewardContext) -> torch.Tensor:
    if ctx.ground_truth_match is None:
        raise ValueError("reward term 'ground_truth_grasp' needs the target's ground-truth grasps, which this env "
                         "does not provide; drop the term (reward.terms.ground_truth_grasp)")
    return (ctx.grasp_called & ctx.ground_truth_match).float()


def failed_call(ctx: RewardContext, radius: float, discount: float = 1.0) -> torch.Tensor:
    missed = ctx.grasp_called & (ctx.ee_target_distance >= radius)
    left = (ctx.max_episode_steps - ctx.episode_step).clamp(min=0).float()
    if discount < 1.0:
        left = (1.0 - torch.pow(discount, left)) / (1.0 - discount)
    return torch.where(missed, left, torch.zeros_like(left))


def slack(ctx: RewardContext) -> torch.Tensor:
    return torch.ones_like(ctx.score_sum)


def force(ctx: RewardContext) -> torch.Tensor:
    return ctx.contact_force


def reach(ctx: RewardContext) -> torch.Tensor:
    return ctx.prev_ee_target_distance - ctx.ee_target_distance


REWARD_TERMS: dict[str, Callable[..., torch.Tensor]] = {
    "o2g": o2g,
    "success": success,
    "grasp_success": grasp_success,
    "ground_truth_grasp": ground_truth_grasp,
    "slack": slack,
    "failed_call": failed_call,
    "force": force,
    "reach": reach,
}
"""Reward terms by name; each is ``term(ctx, **params) -> (N,)``."""

PARAM_CHECKS: dict[str, Callable[..., str | None]] = {
    "failed_call": lambda radius, discount=1.0: (
        None if 0.0 < float(discount) <= 1.0 else f"discount must be in (0, 1] (the PPO gamma), got {discount}"),
    "o2g": lambda gg_scale=1.0, sigma_horizon=None: (
        f"sigma_horizon must be >= 1 policy step or null (the episode length), got {sigma_horizon}"
        if sigma_horizon is not None and int(sigma_horizon) < 1 else None),
    "grasp_success": lambda distance=0.10, angle_deg=10.0: (
        None if float(distance) > 0 and 0 < float(angle_deg) <= 180
        else f"distance must be > 0 m and angle_deg in (0, 180], got {distance}, {angle_deg}"),
}
"""Range checks of a term's parameters, run by :func:`make_reward`: ``check(**params)`` returns the
problem, or None."""


TERM_PARTS: dict[str, Callable[..., dict[str, torch.Tensor]]] = {"o2g": o2g_parts}
"""Terms that are a sum of named parts: :class:`Reward` computes them from their parts, once, and
keeps the weighted parts for the logs (``Reward/o2g.r_go``, ``Reward/o2g.r_gg``)."""


class Reward:
    """Weighted sum of named terms; :meth:`__call__` returns the total and each weighted term, and
    leaves the weighted parts of the :data:`TERM_PARTS` terms in :attr:`sub_parts` ("term.part")."""

    def __init__(self, terms: list[tuple[str, float, Callable[..., torch.Tensor], dict]]):
        self.terms = terms
        self.sub_parts: dict[str, torch.Tensor] = {}

    @property
    def names(self) -> list[str]:
        return [name for name, *_ in self.terms]

    def __call__(self, ctx: RewardContext) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        parts, self.sub_parts = {}, {}
        for name, weight, fn, params in self.terms:
            if name in TERM_PARTS:
                pieces = {f"{name}.{k}": weight * v for k, v in TERM_PARTS[name](ctx, **params).items()}
                self.sub_parts.update(pieces)
                parts[name] = sum(pieces.values())
            else:
                parts[name] = weight * fn(ctx, **params)
        total = torch.zeros_like(ctx.score_sum)
        for value in parts.values():
            total = total + value
        return total, parts


def make_reward(terms_cfg) -> Reward:
    """Validate ``terms_cfg`` ({name: {weight: float, params: {...}}}) against the registry.

    Raises ValueError naming an unknown term (and listing the known ones), an unknown or missing
    parameter (and listing the term's parameters), or a non-finite weight."""
    if not terms_cfg:
        raise ValueError(f"reward.terms is empty; known terms: {', '.join(sorted(REWARD_TERMS))}")
    terms = []
    for name, spec in terms_cfg.items():
        if name not in REWARD_TERMS:
            raise ValueError(f"unknown reward term {name!r}; known terms: {', '.join(sorted(REWARD_TERMS))}")
        fn = REWARD_TERMS[name]
        if spec is None or "weight" not in spec:
            raise ValueError(f"reward term {name!r} needs a weight (reward.terms.{name}.weight)")
        extra = [k for k in spec if k not in ("weight", "params")]
        if extra:
            raise ValueError(f"reward term {name!r}: unknown key {extra[0]!r}; a term has 'weight' and 'params'")
        weight = float(spec["weight"])
        if not math.isfinite(weight):
            raise ValueError(f"reward term {name!r}: weight must be finite, got {weight}")
        params = dict(spec.get("params") or {})
        accepted = [p for p in inspect.signature(fn).parameters if p != "ctx"]
        unknown = [p for p in params if p not in accepted]
        if unknown:
            raise ValueError(f"reward term {name!r} has no parameter {unknown[0]!r}; its parameters: "
                             f"{', '.join(accepted) or '(none)'}")
        try:
            inspect.signature(fn).bind(None, **params)
        except TypeError as err:
            raise ValueError(f"reward term {name!r}: {err}; its parameters: {', '.join(accepted) or '(none)'}") from err
        problem = PARAM_CHECKS[name](**params) if name in PARAM_CHECKS else None
        if problem:
            raise ValueError(f"reward term {name!r}: {problem}")
        terms.append((name, weight, fn, params))
    return Reward(terms)
