"""Accuracy of OM and the paper's three baselines on held-out robots, beside the paper.

    .venv/bin/python bench/accuracy.py --robots N [--dataset DIR] [--out DIR] [--epochs 30]
        [--width 64] [--workers 1] [--models om,om-rm_xyz,bl-lstm,bl-mlp] [--trials 10] [--steps 10]

Generates a dataset of N robots into --dataset (or reuses the one already there), trains
each model with run_training on the same split, evaluates it on the held-out robots and
prints the table; --out gets the model registry, each model's report, and accuracy.png
(the paper's Fig. 4 for all models). The paper trained on 160,092 robots for 800 epochs
with H = 512; expect far lower numbers from small N.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from morphid.schemas.constants import (
    DEFAULT_STEPS,
    DEFAULT_TRIALS,
    PAPER_ERR_DIST_MEAN_ALL,
    PAPER_JNT_ACC_MEAN,
    PAPER_LEG_ACC,
)
from morphid.schemas.dataset_layout import NotADatasetError
from morphid.schemas.generation import GenerateSpec
from morphid.trainer.config import TrainConfig
from morphid.trainer.dataset import Dataset
from morphid.trainer.metrics import Metrics
from morphid.trainer.models import ARCHITECTURES
from morphid.trainer.plots import accuracy_bars
from morphid.trainer.training import run_training
from morphid.workers.generate import run_generation

PAPER_MODELS = ("om", "om-rm_xyz", "bl-lstm", "bl-mlp")


def dataset_for(args: argparse.Namespace) -> Dataset:
    """The dataset at --dataset, generated first if there is none."""
    root = Path(args.dataset or Path(tempfile.gettempdir()) / f"morphid-accuracy-{args.robots}-{args.seed}")
    try:
        return Dataset.open(root)
    except NotADatasetError:
        spec = GenerateSpec(robots=args.robots, seed=args.seed, babbling={"trials": args.trials, "steps": args.steps})
        print(f"generating {args.robots} robots into {root} ...", flush=True)
        run_generation(spec, str(root), root.name.lower())
        return Dataset.open(root)


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", type=int, required=True)
    parser.add_argument("--dataset", help="dataset folder (reused when it holds one)")
    parser.add_argument("--out", type=Path, default=Path("bench-accuracy"))
    parser.add_argument("--models", default=",".join(PAPER_MODELS))
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--width", type=int, default=64)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--trials", type=int, default=DEFAULT_TRIALS)
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    dataset = dataset_for(args)
    results: dict[str, tuple[str, Metrics, Metrics]] = {}
    for name in args.models.split(","):
        config = TrainConfig(
            dataset=dataset.root,
            registry=str((args.out / "models").resolve()),
            architecture=name,
            width=args.width,
            epochs=args.epochs,
            batch_size=args.batch_size,
            workers=args.workers,
            split_seed=args.seed,
        )
        registered = run_training(
            config,
            lambda e, n, m, name=name: print(
                f"  {name} epoch {e}/{n}: loss {m['train_loss']:.3f} val {m['val_loss']:.3f} val Tot-Acc {m['val_tot_acc']:.3f}",
                flush=True,
            ),
        )
        label = ARCHITECTURES[name].label
        metrics = registered.card.metrics
        results[name] = (label, Metrics.from_dict(metrics["test_windows"]), Metrics.from_dict(metrics["test_robots"]))
        print(f"{name}: registered v{registered.version}, report {registered.path / 'report.md'}", flush=True)

    test_robots = next(iter(results.values()))[2].count
    print(
        f"\n{dataset.info.dataset_id}: {dataset.info.counts.robots} robots, {test_robots} held out; "
        f"H = {args.width}, {args.epochs} epochs max. Per window; robot = all its trials combined."
    )
    print(
        "| model | Leg-Acc | Leg-Acc 15 | Jnt-Acc | Tot-Acc | exact | Err-Dist | robot Tot-Acc | robot exact "
        "| paper Leg-Acc | paper Jnt-Acc | paper Err-Dist |"
    )
    print("|---" * 12 + "|")
    for label, w, r in results.values():
        print(
            f"| {label} | {w.leg_acc:.3f} | {w.leg_acc_unordered:.3f} | {w.jnt_acc_mean:.3f} | {w.tot_acc:.3f} | "
            f"{w.exact_rate:.3f} | {w.err_dist_mean_all:.3f} | {r.tot_acc:.3f} | {r.exact_rate:.3f} | "
            f"{_cell(PAPER_LEG_ACC.get(label))} | {_cell(PAPER_JNT_ACC_MEAN.get(label))} | "
            f"{_cell(PAPER_ERR_DIST_MEAN_ALL.get(label))} |"
        )
    figure = accuracy_bars(
        {label: (label, w) for label, w, _ in results.values()},
        args.out / "accuracy.png",
        f"per model on {test_robots} held-out robots' windows of {dataset.info.dataset_id}, beside the paper",
    )
    print(f"\nFig. 4: {figure}")


if __name__ == "__main__":
    main()
