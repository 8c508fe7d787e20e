"""Learning curves of a training run from its TensorBoard log, as a PNG.

    python tools/plot_training.py RUN_DIR [RUN_DIR ...] --out docs/images/learning_curve.png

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


def load_scalars(run: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(run.glob("events.out.tfevents.*"))
    if not files:
        raise FileNotFoundError(f"no TensorBoard event file in {run}")
    out: dict[str, list[tuple[int, float]]] = {}
    for f in files:
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend((e.step, e.value) for e in acc.Scalars(tag))
    return {k: sorted(v) for k, v in out.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--steps-per-iteration", type=int, default=0,
                   help="env-steps per iteration (num_envs x num_steps_per_env); 0 = read Perf/total_fps x time")
    p.add_argument("--labels", default="", help="comma-separated labels (default: folder names)")
    args = p.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = args.labels.split(",") if args.labels else [r.name for r in args.runs]
    runs = [load_scalars(run) for run in args.runs]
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
            it = [s for s, _ in points]
            x = [i * args.steps_per_iteration / 1e6 for i in it] if args.steps_per_iteration else it
            ax.plot(x, [v for _, v in points], label=label)
            ax.set_title(title)
            ax.set_xlabel("env-steps [M]" if args.steps_per_iteration else "iteration")
            ax.grid(alpha=0.3)
            print(f"{label:>20} {tag:>32}: first {points[0][1]:9.4f} (it {points[0][0]}), "
                  f"last {points[-1][1]:9.4f} (it {points[-1][0]}), max {max(v for _, v in points):9.4f}")
    axes[0].legend()
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
