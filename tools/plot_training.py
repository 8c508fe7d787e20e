"""Learning curves of a training run from its TensorBoard log, as a PNG.

    python tools/plot_training.py RUN_DIR [RUN_DIR ...] --out docs/images/learning_curve.png
    python tools/plot_training.py --chain A.json B.json ... --out curve.png   # one run in resumed parts
    python tools/plot_training.py --group GAMMA=A.json,B.json --group ReachMM=C.json --out methods.png

A run is a TensorBoard folder, or a training summary JSON (``docs/bench/train_*.json``: its
``scalars_by_iteration``, ``num_envs`` and ``num_steps_per_env``). With ``--chain`` the inputs are
the parts of one resumed run, in order: each part is cut where the next one starts, and env-steps
accumulate over the parts at each part's own worlds x steps per iteration. Each ``--group
LABEL=PART,PART,...`` is one such chain under its own label, so several methods' resumed runs share
one figure.

Plots, against env-steps: mean episode reward, success rate, GazeSR, GraspSR and the number of
valid fused grasps; one line per run (labelled by folder name). Prints the first and last values.
"""

from __future__ import annotations

import argparse
from pathlib import Path

TAGS = [("Train/mean_reward", "mean episode reward"), ("Episode/success", "success rate"),
        ("Episode/gaze_sr", "GazeSR"), ("Episode/grasp_sr", "GraspSR"),
        ("Perception/valid_fused_grasps", "valid fused grasps / world")]
CURRICULUM_TAGS = [("Curriculum/mean_level", "mean spawn level"),
                   ("Curriculum/success_top_level", "success at the task's own spawn")]


def is_wall_time_tag(tag: str) -> bool:
    """rsl-rl also logs some scalars against wall-time seconds (``Train/mean_reward/time``): not iterations."""
    return tag.endswith("/time")


def load_event_file(path: Path) -> dict[str, list[tuple[int, float]]]:
    """(iteration, value) per tag of one TensorBoard event file, wall-time-indexed tags left out."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(path), size_guidance={"scalars": 0})
    acc.Reload()
    return {tag: sorted((e.step, e.value) for e in acc.Scalars(tag)) for tag in acc.Tags()["scalars"]
            if not is_wall_time_tag(tag)}


def load_scalars(run: Path) -> dict[str, list[tuple[int, float]]]:
    """(iteration, value) per tag of a TensorBoard folder's event files (wall-time-indexed tags left out:
    their steps are seconds, and a resumed part starts at its first iteration)."""
    files = sorted(run.glob("events.out.tfevents.*"))
    if not files:
        raise FileNotFoundError(f"no TensorBoard event file in {run}")
    out: dict[str, list[tuple[int, float]]] = {}
    for f in files:
        for tag, rows in load_event_file(f).items():
            out.setdefault(tag, []).extend(rows)
    return {k: sorted(v) for k, v in out.items()}


def load_summary(path: Path) -> tuple[dict[str, list[tuple[int, float]]], int]:
    """Scalars and env-steps per iteration of a training summary JSON."""
    import json

    data = json.loads(path.read_text())
    missing = [k for k in ("scalars_by_iteration", "num_envs", "num_steps_per_env") if k not in data]
    if missing:
        raise ValueError(f"{path}: not a training summary (missing {', '.join(missing)})")
    scalars = {tag: sorted((int(i), float(v)) for i, v in rows) for tag, rows in data["scalars_by_iteration"].items()
               if not is_wall_time_tag(tag)}
    return scalars, int(data["num_envs"]) * int(data["num_steps_per_env"])


def chain_env_steps(parts: list[tuple[dict[str, list[tuple[int, float]]], int]]) -> dict[str, list[tuple[float, float]]]:
    """One run from its resumed parts: (env-steps, value) per tag, each part cut where the next starts.

    A part starts at its first logged iteration; iteration i of part k sits at the env-steps of all
    iterations before part k's start (at their parts' rates) plus (i - start_k) x part k's rate."""
    starts = [min(i for rows in scalars.values() for i, _ in rows) for scalars, _ in parts]
    offsets = [0.0]
    for k in range(1, len(parts)):
        offsets.append(offsets[-1] + (starts[k] - starts[k - 1]) * parts[k - 1][1])
    out: dict[str, list[tuple[float, float]]] = {}
    for k, (scalars, rate) in enumerate(parts):
        end = starts[k + 1] if k + 1 < len(parts) else None
        for tag, rows in scalars.items():
            out.setdefault(tag, []).extend((offsets[k] + (i - starts[k]) * rate, v) for i, v in rows
                                           if i >= starts[k] and (end is None or i < end))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="*", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--steps-per-iteration", type=int, default=0,
                   help="env-steps per iteration (num_envs x num_steps_per_env); 0 = read Perf/total_fps x time")
    p.add_argument("--labels", default="", help="comma-separated labels (default: folder names)")
    p.add_argument("--chain", action="store_true", help="the inputs are the resumed parts of one run, in order")
    p.add_argument("--group", action="append", default=[], metavar="LABEL=PART[,PART...]",
                   help="one labelled run from its training summaries, chained in order (repeatable)")
    args = p.parse_args(argv)
    if args.group and (args.runs or args.chain):
        p.error("--group takes the place of positional runs and --chain: give every run as a --group")
    if not args.group and not args.runs:
        p.error("give runs (TensorBoard folders or training summaries) or --group LABEL=PART,...")
    groups = []
    for spec in args.group:
        label, sep, paths = spec.partition("=")
        if not sep or not label or not paths:
            p.error(f"--group {spec!r}: expected LABEL=PART[,PART...] (e.g. GAMMA=a.json,b.json)")
        groups.append((label, [Path(x) for x in paths.split(",")]))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = args.labels.split(",") if args.labels else [r.name for r in args.runs]
    env_steps = args.chain or all(run.suffix == ".json" for run in args.runs)
    if groups:
        runs = [chain_env_steps([load_summary(part) for part in parts]) for _, parts in groups]
        labels, env_steps = [label for label, _ in groups], True
    elif args.chain:
        runs = [chain_env_steps([load_summary(run) for run in args.runs])]
        labels = labels[:1] if args.labels else [args.runs[-1].stem]
    else:
        runs = []
        for run in args.runs:
            if run.suffix == ".json":
                scalars, rate = load_summary(run)
                runs.append({tag: [(i * rate, v) for i, v in rows] for tag, rows in scalars.items()})
            else:
                scalars = load_scalars(run)
                rate = args.steps_per_iteration
                runs.append({tag: [(i * rate, v) for i, v in rows] for tag, rows in scalars.items()} if rate else scalars)
        env_steps = env_steps or bool(args.steps_per_iteration)
    # Runs with the spawn curriculum also get its level and the success at the top level.
    tags = TAGS + [t for t in CURRICULUM_TAGS if any(t[0] in scalars for scalars in runs)]
    cols = min(len(tags), 4)
    rows = -(-len(tags) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    axes = axes.ravel()
    for ax in axes[len(tags):]:
        ax.axis("off")
    for scalars, label in zip(runs, labels):
        for ax, (tag, title) in zip(axes, tags):
            points = scalars.get(tag, [])
            if not points:
                continue
            x = [s / 1e6 for s, _ in points] if env_steps else [s for s, _ in points]
            ax.plot(x, [v for _, v in points], label=label)
            ax.set_title(title)
            ax.set_xlabel("env-steps [M]" if env_steps else "iteration")
            ax.grid(alpha=0.3)
            at = "M env-steps" if env_steps else "it"
            first, last = (points[0][0] / 1e6, points[-1][0] / 1e6) if env_steps else (points[0][0], points[-1][0])
            print(f"{label:>20} {tag:>32}: first {points[0][1]:9.4f} ({at} {first:g}), "
                  f"last {points[-1][1]:9.4f} ({at} {last:g}), max {max(v for _, v in points):9.4f}")
    axes[0].legend()
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
