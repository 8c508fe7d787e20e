"""Merge the JSON files of evaluation shards (``tools/eval.py eval.first_episode=K eval.num_episodes=N``)
into one result, as if one job had played them all.

    python tools/merge_evals.py OUT.json SHARD.json [SHARD.json ...]

The shards must share robot, episode set, method, checkpoint and seed, and no episode may appear in
two of them. Writes ``OUT.json`` (the rates over the union, ``per_episode`` in episode order,
``shards``: each input's file, commit, device, episode range and completeness, ``by_target`` as
``tools/eval.py`` writes it) and prints the
markdown row of ``tools/eval.py`` beside it (``OUT.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gamma_newton.eval.episodes import load_episode_set  # noqa: E402
from gamma_newton.eval.runner import RESULTS_TABLE_HEADER, EpisodeResults, results_by_target, results_row  # noqa: E402

SAME = ("robot", "episode_set", "episode_set_digest", "method", "checkpoint", "seed", "targets")  # shards of one evaluation agree on these


def merge(records: list[dict], names: list[str]) -> dict:
    """One record from shard records (see the module docstring); raises ValueError on a mismatch."""
    if not records:
        raise ValueError("no shard given")
    for key in SAME:
        values = {json.dumps(r.get(key)) for r in records}
        if len(values) > 1:
            raise ValueError(f"the shards differ in {key!r}: {', '.join(sorted(values))}; merge shards of one evaluation only")
    keys = set(records[0]["per_episode"])
    for r, name in zip(records, names):
        if set(r["per_episode"]) != keys:
            raise ValueError(f"{name}: its per-episode fields differ from {names[0]}'s")
    per = {k: np.concatenate([np.asarray(r["per_episode"][k], dtype=float) for r in records]) for k in keys}
    ids = per["episode_id"].astype(int)
    unique, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        raise ValueError(f"episodes {unique[counts > 1][:10].tolist()} appear in more than one shard")
    order = np.argsort(ids)
    results = EpisodeResults({k: v[order] for k, v in per.items()})
    results["finished"] = results["finished"].astype(bool)
    summary = results.summary()
    first = records[0]
    shards = [{"file": name, "commit": r.get("commit"), "device": r.get("device"),
               "first_episode": int(r.get("first_episode", 0)), "episodes": int(r["episodes"]),
               "complete": bool(r.get("complete", True))} for r, name in zip(records, names)]
    commits = sorted({str(r.get("commit")) for r in records})
    by_target = results_by_target(results, load_episode_set(first["robot"], first["episode_set"]))
    return {**summary, **{k: first.get(k) for k in SAME}, "commit": "+".join(commits),
            "complete": all(s["complete"] for s in shards), "shards": shards, "by_target": by_target,
            "per_episode": {k: (v.astype(int) if k == "episode_id" else v).tolist() for k, v in results.items()}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out", type=Path)
    p.add_argument("shards", nargs="+", type=Path)
    args = p.parse_args(argv)
    records = []
    for path in args.shards:
        try:
            records.append(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError) as exc:
            raise SystemExit(f"{path}: not a readable eval JSON ({exc}); give files that tools/eval.py wrote")
    try:
        record = merge(records, [str(s) for s in args.shards])
    except ValueError as exc:
        raise SystemExit(f"cannot merge: {exc}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    row = results_row(record)
    args.out.with_suffix(".md").write_text(RESULTS_TABLE_HEADER + "\n" + row + "\n")
    print(RESULTS_TABLE_HEADER + "\n" + row)
    print(f"merged {len(records)} shards, {record['episodes']} episodes; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
