"""Replay a chain of small torch operations as one CUDA graph.

A batched torch function made of many small operators (the oracle's per-step arm IK: about 24,000
of them) is bound by kernel launches on a GPU, whatever the batch size. :class:`GraphedCall`
captures it once per input shape into a ``torch.cuda.CUDAGraph`` and replays that graph afterwards:
one launch from the host instead of one per operator.

The function must have fixed-shape tensor inputs and outputs and must not synchronise with the host
(no ``.item()``, no boolean indexing, no data-dependent shapes). The first call runs it eagerly with
CUDA's sync check set to raise, so a function that synchronises is never captured. If the capture
fails anyway (the device's random generator is then restored), or the first replay disagrees with
the eager result, the call warns once, says why, and stays eager: a slower oracle, never a wrong
one. On the CPU it is always eager.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import torch

log = logging.getLogger(__name__)


class GraphedCall:
    """``GraphedCall(fn, name)(*tensors)`` returns what ``fn(*tensors)`` returns (a tensor or a tuple).

    Args:
        fn: function of tensors only, all on one device; its outputs are fresh tensors.
        name: what the warnings call it.
        enabled: False: always eager.
        check_atol: largest absolute difference between the first replay and the eager result that
            counts as equal (capture changes nothing numerically; the margin allows for atomics and
            reduction orders that differ run to run).
    """

    def __init__(self, fn: Callable[..., torch.Tensor | tuple[torch.Tensor, ...]], name: str, *, enabled: bool = True,
                 check_atol: float = 1e-4):
        self.fn = fn
        self.name = name
        self.enabled = enabled
        self.check_atol = check_atol
        self._graph: torch.cuda.CUDAGraph | None = None
        self._static_in: tuple[torch.Tensor, ...] = ()
        self._static_out: tuple[torch.Tensor, ...] = ()
        self._single = True
        self._key: tuple | None = None
        self.failure: str | None = None
        """Why the call runs eager on CUDA (None while the graph is in use or not yet tried)."""

    @property
    def captured(self) -> bool:
        """Whether calls replay a captured graph."""
        return self._graph is not None

    def __call__(self, *args: torch.Tensor):
        if not self.enabled or self.failure is not None or not args[0].is_cuda:
            return self.fn(*args)
        key = tuple((a.shape, a.dtype, a.device) for a in args)
        if key != self._key:
            return self._capture(args, key)
        for static, a in zip(self._static_in, args):
            static.copy_(a)
        self._graph.replay()
        # Clones: the graph's outputs are overwritten by the next replay.
        outs = tuple(o.clone() for o in self._static_out)
        return outs[0] if self._single else outs

    def _capture(self, args: tuple[torch.Tensor, ...], key: tuple):
        device = args[0].device
        self._graph, self._key = None, None
        # A function that waits for the device cannot be captured. Find out eagerly, with CUDA's
        # sync check raising, instead of in a capture that breaks off.
        previous = torch.cuda.get_sync_debug_mode()
        torch.cuda.set_sync_debug_mode("error")
        try:
            expected = self.fn(*args)
        except RuntimeError as exc:
            self.failure = f"it synchronises with the host ({exc})"
        finally:
            torch.cuda.set_sync_debug_mode(previous)
        if self.failure is not None:
            log.warning("%s: not captured as a CUDA graph, running eagerly: %s", self.name, self.failure)
            return self.fn(*args)
        generator, generator_state = device_generator_state(device)
        try:
            static_in = tuple(a.clone() for a in args)
            side = torch.cuda.Stream(device=device)
            side.wait_stream(torch.cuda.current_stream(device))
            with torch.cuda.stream(side):  # warm-up off the capture (lazy inits, workspaces)
                for _ in range(2):
                    self.fn(*static_in)
            torch.cuda.current_stream(device).wait_stream(side)
            graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(graph):
                out = self.fn(*static_in)
            single = isinstance(out, torch.Tensor)
            static_out = (out,) if single else tuple(out)
            graph.replay()
            want = (expected,) if single else tuple(expected)
            worst = max(float((o.double() - w.double()).abs().nan_to_num(0.0).max()) if o.numel() else 0.0
                        for o, w in zip(static_out, want))
            nan_mismatch = any(bool((o.isnan() != w.isnan()).any()) for o, w in zip(static_out, want))
            if worst > self.check_atol or nan_mismatch:
                raise RuntimeError(f"the replay differs from the eager result by {worst:.3g} (tolerance {self.check_atol:g})"
                                   + (", NaNs differ" if nan_mismatch else ""))
        except Exception as exc:  # noqa: BLE001 - any capture problem means: stay eager
            self.failure = f"{type(exc).__name__}: {exc}"
            log.warning("%s: CUDA graph capture failed, running eagerly (%s)", self.name, self.failure)
            recover_from_failed_capture(device, generator, generator_state)
            return expected
        self._graph, self._static_in, self._static_out, self._single, self._key = graph, static_in, static_out, single, key
        log.info("%s: captured as a CUDA graph (first replay within %.2g of eager)", self.name, worst)
        return expected


def device_generator_state(device: torch.device) -> tuple[torch.Generator, torch.Tensor]:
    """The device's default random generator and its state, taken before a capture so that
    :func:`recover_from_failed_capture` can put it back."""
    generator = torch.cuda.default_generators[device.index if device.index is not None else torch.cuda.current_device()]
    return generator, generator.get_state()


def recover_from_failed_capture(device: torch.device, generator: torch.Generator, state: torch.Tensor) -> None:
    """Let a capture that broke off settle, then give the device's random generator its ``state``
    back: a broken capture leaves it marked as capturing, and every later random draw on the device
    fails ("Offset increment outside graph capture")."""
    try:
        torch.cuda.synchronize(device)
    except Exception:  # noqa: BLE001 - the capture's own error is what gets reported
        pass
    fresh = torch.Generator(device=device)
    fresh.set_state(state)
    generator.graphsafe_set_state(fresh.graphsafe_get_state())
