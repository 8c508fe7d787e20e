"""What the task's term registries share: checking the names a config lists against a registry."""

from __future__ import annotations

__all__ = ["check_term_names"]


def check_term_names(names, registry, key: str, what: str) -> list[str]:
    """``names`` (the list at config ``key``, e.g. ``task.state``) as a list; ValueError naming an empty
    list, an unknown or a repeated name, with the known ones (``what``: the kind of term, in messages)."""
    names = list(names)
    if not names:
        raise ValueError(f"{key} is empty; known {what}s: {', '.join(registry)}")
    for name in names:
        if name not in registry:
            raise ValueError(f"unknown {what} {name!r} in {key}; known: {', '.join(registry)}")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"{key} lists {repeated[0]!r} twice")
    return names
