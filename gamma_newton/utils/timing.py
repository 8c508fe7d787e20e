"""Time named phases of a step, for benches only; disabled, a phase costs one attribute test.

Enabled, every phase boundary waits for the device (Warp and torch work alike), so a phase's time
is its device time plus its launch overhead, and the phases of a step no longer overlap. A bench
therefore times the whole step unsynchronised for throughput and the phases in separate, enabled
passes for the breakdown.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Iterator

from gamma_newton.utils.runs import synchronize

__all__ = ["PhaseTimer"]


class PhaseTimer:
    """Accumulated seconds per phase name while :attr:`enabled`; ``calls`` counts the entries."""

    def __init__(self, device: str, enabled: bool = False):
        self.device = device
        self.enabled = enabled
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._open: dict[str, float] = {}

    def reset(self) -> None:
        self.seconds.clear()
        self.calls.clear()
        self._open.clear()

    def begin(self, name: str) -> None:
        """Start timing ``name`` (ended by :meth:`end`); a no-op while disabled."""
        if self.enabled:
            synchronize(self.device)
            self._open[name] = time.perf_counter()

    def end(self, name: str) -> None:
        if self.enabled and name in self._open:
            synchronize(self.device)
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - self._open.pop(name)
            self.calls[name] = self.calls.get(name, 0) + 1

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """``with timer.phase(name):`` times the block as :meth:`begin` / :meth:`end` do."""
        self.begin(name)
        try:
            yield
        finally:
            self.end(name)
