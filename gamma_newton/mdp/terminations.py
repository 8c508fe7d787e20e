"""Episode terminations as named, registered terms.

Each term is ``term(ctx) -> (N,) bool`` on a :class:`TerminationContext` of the step; ``task.terminations``
lists the terms that end an episode. A term is of one :class:`Ending` kind, which says what the
episode's end means to PPO and to the metrics:

- ``call``: the grasp call. Success, GazeSR and GraspSR are measured on the state at that moment; the
  episode ends (or, with the lift test, goes on to the lift).
- ``time_out``: a truncation (rsl-rl bootstraps the value there); the metrics are measured too, and a
  time-out fails GraspSR and success (no call).
- ``failure``: a terminal state without a call; measured like a time-out, not bootstrapped.

The GAMMA task needs ``grasp_call``; a new ending is one function with its kind in
:data:`TERMINATION_TERMS` and its name in ``task.terminations``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Callable

import torch

from gamma_newton.mdp.terms import check_term_names

__all__ = ["Ending", "TERMINATION_TERMS", "TerminationContext", "Terminations", "TerminationTerm", "make_terminations"]


class Ending(StrEnum):
    CALL = "call"
    TIME_OUT = "time_out"
    FAILURE = "failure"


@dataclass
class TerminationContext:
    """What the termination terms of one step may read; tensors (N, ...) on the env's device."""

    actions: torch.Tensor
    """(N, A) the step's actions, clamped to [-1, 1]; the last one is the gripper's."""
    episode_step: torch.Tensor
    """(N,) policy steps since the episode began (after this step)."""
    max_episode_steps: int
    """t_max [policy steps]."""
    grasp_action_threshold: float
    """A gripper action above this calls the grasp (``task.grasp_action_threshold``)."""
    sim: object
    """The simulation (:class:`~gamma_newton.envs.mm_env.MobileManipEnv`), for terms on its state."""


@dataclass(frozen=True)
class TerminationTerm:
    fn: Callable[[TerminationContext], torch.Tensor]
    ending: Ending


TERMINATION_TERMS: dict[str, TerminationTerm] = {
    "grasp_call": TerminationTerm(lambda ctx: ctx.actions[:, -1] > ctx.grasp_action_threshold, Ending.CALL),
    "time_out": TerminationTerm(lambda ctx: ctx.episode_step >= ctx.max_episode_steps, Ending.TIME_OUT),
}
"""Termination terms by name."""


class Terminations:
    """The terms of ``task.terminations``, evaluated together: :meth:`__call__` gives the (N,) bool
    masks ``calls``, ``time_outs`` and ``failures`` (each the OR of the terms of that kind)."""

    def __init__(self, names: list[str]):
        self.names = list(names)
        self._by_ending = {e: [TERMINATION_TERMS[n].fn for n in self.names if TERMINATION_TERMS[n].ending == e]
                           for e in Ending}

    def __call__(self, ctx: TerminationContext) -> dict[Ending, torch.Tensor]:
        masks = {}
        for ending, fns in self._by_ending.items():
            mask = torch.zeros_like(ctx.episode_step, dtype=torch.bool)
            for fn in fns:
                mask = mask | fn(ctx)
            masks[ending] = mask
        return masks


def make_terminations(names) -> Terminations:
    """``task.terminations`` checked against the registry: ValueError naming an unknown or repeated
    term (and the known ones), or a list without the grasp call."""
    names = check_term_names(names, TERMINATION_TERMS, "task.terminations", "termination term")
    if not any(TERMINATION_TERMS[n].ending == Ending.CALL for n in names):
        raise ValueError("task.terminations needs the grasp call (grasp_call): GraspSR and success are measured there")
    return Terminations(names)
