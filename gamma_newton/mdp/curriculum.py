"""The spawn curriculum of the GAMMA task (``task.curriculum``): each world's level picks how far from
the target its next episode spawns (:class:`~gamma_newton.envs.mm_env.MobileManipEnv` keeps the spawn
bank and reads the level at every reset); a success moves the world one level up, any other episode
end one down. The top level is the episode's own spawn."""

from __future__ import annotations

import torch

__all__ = ["SpawnCurriculum", "resume_curriculum_levels"]


class SpawnCurriculum:
    """Levels of ``num_levels`` (1: no curriculum) in ``level`` (N,) int32, the simulator's own
    buffer, moved by :meth:`advance`; checkpointed through :meth:`state_dict`."""

    def __init__(self, level: torch.Tensor, num_levels: int, seed: int):
        self.level = level
        self.num_levels = int(num_levels)
        self.seed = int(seed)

    @property
    def enabled(self) -> bool:
        return self.num_levels > 1

    def at_top(self) -> torch.Tensor:
        """(N,) float: 1 where the world's current level is the task's own spawn."""
        return (self.level == self.num_levels - 1).float()

    def advance(self, done: torch.Tensor, success: torch.Tensor) -> None:
        """After the episodes that end (``done`` (N,) bool): one level up on ``success`` (N,) > 0, one
        down otherwise, within the levels; the new level applies from the world's next reset. A
        blow-up is not ``done`` here: it has no outcome and keeps the level."""
        if not self.enabled:
            return
        step = torch.where(success > 0, 1, -1).to(self.level.dtype)
        moved = (self.level + step).clamp(0, self.num_levels - 1)
        self.level.copy_(torch.where(done, moved, self.level))

    def log(self, top_level_episodes: torch.Tensor, success_top_level: torch.Tensor) -> dict[str, torch.Tensor]:
        """TensorBoard scalars from the recent episodes' means of :meth:`at_top` and success x at_top."""
        if not self.enabled:
            return {}
        return {"Curriculum/mean_level": self.level.float().mean(),
                "Curriculum/top_level_episodes": top_level_episodes,
                # success over the recent episodes that spawned as the task does
                "Curriculum/success_top_level": success_top_level / top_level_episodes.clamp(min=1e-6)}

    def state_dict(self) -> dict:
        """``curriculum_level`` (N,) int32 on the CPU; empty without a curriculum."""
        return {"curriculum_level": self.level.cpu().clone()} if self.enabled else {}

    def load_state_dict(self, state: dict) -> str | None:
        """Restore :meth:`state_dict`; returns a note saying how the levels were set.

        A checkpoint from another number of worlds gives each world a level drawn from the saved
        ones (the run goes on at the difficulty it reached, not at level 0); one without levels, or
        with levels beyond this task's, starts every world at 0."""
        if not self.enabled:
            return None
        num_envs = self.level.numel()
        generator = torch.Generator().manual_seed(self.seed)
        level = resume_curriculum_levels(state.get("curriculum_level"), num_envs, self.num_levels, generator)
        if level is None:
            return "curriculum: the checkpoint holds no levels for this task; every world starts at level 0"
        self.level.copy_(level.to(self.level.device))
        saved = state["curriculum_level"].numel()
        # The running episodes spawned at level 0; the restored levels apply from their next reset.
        how = "restored" if saved == num_envs else f"drew from the {saved} saved worlds"
        return f"curriculum: {how} the levels of {num_envs} worlds (mean {level.float().mean():.2f})"


def resume_curriculum_levels(saved, num_envs: int, num_levels: int, generator: torch.Generator) -> torch.Tensor | None:
    """Curriculum levels (num_envs,) int32 for a resumed run, from a checkpoint's saved levels.

    ``saved``: (M,) integer levels of the checkpoint's M worlds, or None. The same count is kept as
    is; another count draws each world's level uniformly from the saved ones (with replacement), so
    the distribution over levels carries over. None when there is nothing valid to restore (no
    levels, or one at or beyond ``num_levels``).
    """
    if not isinstance(saved, torch.Tensor) or saved.ndim != 1 or saved.numel() == 0:
        return None
    saved = saved.to("cpu", torch.int32)
    if int(saved.min()) < 0 or int(saved.max()) >= num_levels:
        return None
    if saved.numel() == num_envs:
        return saved.clone()
    return saved[torch.randint(saved.numel(), (num_envs,), generator=generator)]
