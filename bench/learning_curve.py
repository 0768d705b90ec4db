"""Held-out accuracy against the number of training robots: how many robots to generate.

    .venv/bin/python bench/learning_curve.py --dataset RUN [--held-out-shards 16]
        [--sizes 100,200,400,800,1600,2000] [--models om,om-pose+mirror] [--epochs 60]
        [--width 64] [--learning-rate 1e-3] [--monitor val_loss] [--patience 10] [--seed S] [--out DIR]
        [--json ROWS] [--include EARLIER_ROWS ...] [--plot PNG]
        [--changed RANDOMISED_RUN [--changed-held-out-shards 16] [--sensors JSON] [--world-plot PNG]]
        [--reuse-models]
    (--sizes "" trains nothing and plots the --include rows)

One generation run serves every size: its first --held-out-shards shards are the test set
of every point (the same robots throughout, so the curve is not moved by which robots it
is scored on), and each size trains on the robots that follow (the smaller sets are
prefixes of the larger, as a longer run grows them). Each block is published as a dataset
of its own whose shards are links to the run's, so the curve can start while the run is
still writing its later shards. Accuracy is per robot, its trials combined. A model name
takes "+mirror", "+rename" (legs 1 and 2 renamed), "+noise" and "+sensors" (trained on the
recordings as --sensors would make them, drawn from the run's seed) for the augmentations
and "@W" for its own width H.

With --changed, every model is also scored on a changed world: the first --held-out-shards
shards of a run generated with randomised physics (`morphid generate --friction ...`),
read through --sensors (a SensorModel as JSON; default: a tracking camera's and encoders'
noise, a pose stream one sub-step late, 0.5 deg encoder offsets, 1 cm drift), beside the
nominal held-out set; the rows gain changed_leg_acc, changed_jnt_acc_mean and
changed_exact_rate, and changed_by_friction: the changed set's accuracy in bins of each
robot's contact friction (its drawn ground and foot factors multiplied, from the run's
meta/robots.parquet), which --world-plot
draws for every model. --changed-held-out-shards is the changed set's size in shards
(default: --held-out-shards). To compare a model trained on randomised data, pass the
randomised run as --dataset and --changed (its training robots then follow its
--changed-held-out-shards) and a fixed-world run as --nominal (its first shards are the
nominal held-out set).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
from morphid.schemas.constants import (
    DROPOUT,
    NUM_JOINT_CODES,
    NUM_LEG_CLASSES,
    PAPER_JNT_ACC_MEAN,
    PAPER_LEG_ACC,
    PAPER_TRAIN_ROBOTS,
    TARGET_SCALE_RAD,
    WEIGHT_DECAY,
)
from morphid.schemas.dataset_format import RobotRow, column_array, field_shape, robots_schema, shard_name
from morphid.schemas.dataset_info import DatasetCounts, DatasetInfo, ShardInfo
from morphid.schemas.dataset_layout import DatasetLayout, file_sha256, read_trials
from morphid.schemas.generation import GenerateSpec
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.schemas.version import __version__
from morphid.schemas.world import SensorModel
from morphid.trainer.config import TrainConfig
from morphid.trainer.dataset import Dataset
from morphid.trainer.evaluation import evaluate_model
from morphid.trainer.registry import ModelRegistry
from morphid.trainer.training import run_training
from morphid.workers.gait import rest_from_targets
from morphid.workers.generate import physics_settings
from morphid.workers.shard_writer import commit_dataset, rows_to_table
from morphid.workers.urdf import urdf_sha256, urdf_xml

RAW = ("targets", "base_position", "base_orientation")

NOISE_STD = 0.1  # "+noise": training-time Gaussian noise, in input stds
CHANGED_SENSORS = SensorModel(  # --changed's default: a real robot's sensors
    noise=NoiseModel.camera_and_encoders(),
    pose_delay_s=0.125,
    encoder_offset_std_rad=math.radians(0.5),
    pose_drift_m=0.01,
)


def robot_rows(shard: Path) -> list[RobotRow]:
    """meta/robots.parquet rows rebuilt from a shard's trial rows, so a run still being
    written can serve: the rest posture is what the targets oscillate about (exact), the
    rest pose the first recorded frame (every trial starts there); the filter's counters
    are not in the shard and read 0."""
    with pq.ParquetFile(shard) as parquet:
        table = read_trials(parquet, ["code", "robot_index", "trial", *RAW])
    first = pc.equal(table.column("trial"), 0)
    table = table.filter(first)
    targets, position, orientation = (column_array(table, n) for n in ("targets", "base_position", "base_orientation"))
    rows = []
    for k, (code, index) in enumerate(zip(table.column("code").to_pylist(), table.column("robot_index").to_pylist())):
        parsed = RobotCode.parse(code)
        rest = rest_from_targets(targets[k]) * TARGET_SCALE_RAD
        rows.append(
            RobotRow(
                index,
                code,
                parsed.labels.leg,
                parsed.labels.joints,
                tuple(rest.tolist()),
                tuple(position[k, 0].tolist()),
                tuple(orientation[k, 0].tolist()),
                urdf_sha256(urdf_xml(parsed)),
                0,
                0,
            )
        )
    return rows


def view(source: Path, shards: range, root: Path, seed: int) -> Dataset:
    """Shards `shards` of the run at `source` as a committed dataset at `root` (links)."""
    layout, source_layout = DatasetLayout.at(root), DatasetLayout.at(source)
    if layout.is_committed():
        return Dataset.open(root)
    infos, robots = [], []
    for index in shards:
        name = shard_name(index)
        target, link = Path(source_layout.shard_file(name)), Path(layout.shard_file(name))
        link.parent.mkdir(parents=True, exist_ok=True)
        if not link.exists():
            os.symlink(target, link)
        rows = robot_rows(target)
        infos.append(
            ShardInfo(
                name=name,
                rows=pq.read_metadata(target).num_rows,
                robots=len(rows),
                sha256=file_sha256(source_layout.filesystem, str(target)),
                bytes=target.stat().st_size,
            )
        )
        robots += rows
    steps = field_shape(pq.read_schema(source_layout.shard_file(shard_name(shards[0]))).field("gait_parameters"))[0]
    trials = sum(i.rows for i in infos)
    spec = GenerateSpec(
        robots=len(robots),
        seed=seed,
        shard_size=infos[0].robots,
        babbling={"trials": max(1, round(trials / len(robots))), "steps": steps},
    )
    info = DatasetInfo(
        generator_version=__version__,
        created_at=datetime.now(UTC),
        dataset_id=root.name,
        physics=physics_settings(),
        generation=spec,
        counts=DatasetCounts(robots=len(robots), trials=trials),
    )
    commit_dataset(str(root), info, rows_to_table(robots, robots_schema()), infos)
    return Dataset.open(root)


def train_config(model: str, dataset: Dataset, registry: Path, args: argparse.Namespace) -> TrainConfig:
    variant, _, width = model.partition("@")
    architecture, *augmentations = variant.split("+")
    return TrainConfig(
        dataset=dataset.root,
        registry=str(registry),
        architecture=architecture,
        name=f"{model.replace('+', '-').replace('@', '-w')}-{dataset.info.counts.robots}",
        width=int(width) if width else args.width,
        epochs=args.epochs,
        learning_rate=args.learning_rate,
        dropout=args.dropout,
        weight_decay=args.weight_decay,
        patience=args.patience,
        monitor=args.monitor,
        test_fraction=0.02,
        val_fraction=0.1,
        mirror="mirror" in augmentations,
        rename_legs="rename" in augmentations,
        noise_std=NOISE_STD if "noise" in augmentations else 0.0,
        sensors=args.sensors if "sensors" in augmentations else None,
        split_seed=args.split_seed,
    )


FRICTION_BINS = (0.36, 0.6, 0.8, 1.0, 1.25, 1.6, 2.25)  # edges of --world-plot's contact-friction bins


def changed_scores(registered, changed: Dataset, sensors: SensorModel, friction: dict[str, float]) -> dict:
    """The model on the changed world's held-out robots, as `sensors` record them, and
    per contact-friction bin (friction: each robot's factor, by code)."""
    evaluation = evaluate_model(registered, changed, sensors)
    metrics = evaluation.robots
    correct = evaluation.robot_predicted == evaluation.robot_truth
    factor = np.array([friction[code] for code in evaluation.robot_codes])
    bins = np.digitize(factor, FRICTION_BINS[1:-1])
    by_friction = [
        {
            "low": FRICTION_BINS[k],
            "high": FRICTION_BINS[k + 1],
            "robots": int(inside.sum()),
            "leg_acc": float(correct[inside, 0].mean()),
            "jnt_acc_mean": float(correct[inside, 1:].mean()),
        }
        for k in range(len(FRICTION_BINS) - 1)
        if (inside := bins == k).any()
    ]
    return {
        "changed_leg_acc": metrics.leg_acc,
        "changed_jnt_acc_mean": metrics.jnt_acc_mean,
        "changed_exact_rate": metrics.exact_rate,
        "changed_by_friction": by_friction,
    }


def drawn_friction(run: Path) -> dict[str, float]:
    """Each robot's contact-friction factor in a committed randomised run, by code: its
    drawn ground and foot factors multiplied, as Bullet combines two bodies' friction."""
    robots = Dataset.open(run).robots()
    product = pc.multiply(robots.column("ground_friction"), robots.column("foot_friction"))
    return dict(zip(robots.column("code").to_pylist(), product.to_pylist()))


def world_plot(rows: list[dict], path: Path) -> None:
    """Held-out accuracy against the contact-friction factor, each model on the changed set
    (points, per bin) beside its accuracy on the nominal held-out set (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharex=True)
    for ax, key, title in ((axes[0], "leg_acc", "Leg-Acc"), (axes[1], "jnt_acc_mean", "Jnt-Acc (mean of 6 joints)")):
        for i, row in enumerate(r for r in rows if "changed_by_friction" in r):
            bins = row["changed_by_friction"]
            x = [(b["low"] + b["high"]) / 2 for b in bins]
            label = f"{row['model']} on {row['trained_on']} ({row['train_robots']:,} robots)"
            ax.plot(x, [b[key] for b in bins], "o-", color=f"C{i}", label=f"{label}: changed world")
            ax.axhline(row[key], color=f"C{i}", ls="--", lw=1, label=f"{label}: nominal held-out")
        ax.axvline(1.0, color="grey", ls=":", lw=1)
        ax.set_ylim(0, 1)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("contact-friction factor drawn, ground x foot (binned)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("held-out robots, trials combined")
    axes[0].legend(fontsize=6, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharex=True)
    for ax, key, title, chance, paper in (
        (axes[0], "leg_acc", "Leg-Acc (ordered face pair, 30 classes)", 1 / NUM_LEG_CLASSES, PAPER_LEG_ACC["OM"]),
        (
            axes[1],
            "jnt_acc_mean",
            "Jnt-Acc (mean of 6 joints, 12 classes)",
            1 / NUM_JOINT_CODES,
            PAPER_JNT_ACC_MEAN["OM"],
        ),
    ):
        for i, model in enumerate(dict.fromkeys(r["model"] for r in rows)):
            part = sorted((r for r in rows if r["model"] == model), key=lambda r: r["train_robots"])
            x, y = [r["train_robots"] for r in part], [r[key] for r in part]
            ax.plot(x, y, "o-", color=f"C{i}", label=model)
            for xi, yi in zip(x, y):
                ax.annotate(f"{yi:.2f}", (xi, yi), textcoords="offset points", xytext=(0, 6), ha="center", fontsize=7)
        ax.plot(
            [PAPER_TRAIN_ROBOTS],
            [paper],
            "*",
            color="k",
            markersize=12,
            label=f"paper OM ({PAPER_TRAIN_ROBOTS:,} robots)",
        )
        ax.axhline(chance, color="grey", ls=":", lw=1, label=f"chance {chance:.3f}")
        ax.set_xscale("log")
        ax.set_ylim(0, 1)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("training robots")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"held-out robots ({rows[0]['test_robots']}), trials combined")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument(
        "--dataset", type=Path, required=True, help="a generation run's folder (committed or still being written)"
    )
    parser.add_argument(
        "--held-out-shards", type=int, default=16, help="its first shards: the test robots of every size"
    )
    parser.add_argument("--sizes", default="100,200,400,800,1600,2000")
    parser.add_argument("--models", default="om,om-pose+mirror")
    parser.add_argument("--epochs", type=int, default=60)
    parser.add_argument("--patience", type=int, default=10)
    parser.add_argument(
        "--monitor", default="val_loss", help="val_loss or val_tot_acc: what picks each run's best epoch"
    )
    parser.add_argument("--width", type=int, default=64)
    parser.add_argument("--learning-rate", type=float, default=1e-3)
    parser.add_argument("--dropout", type=float, default=DROPOUT)
    parser.add_argument("--weight-decay", type=float, default=WEIGHT_DECAY)
    parser.add_argument("--split-seed", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0, help="the run's generation seed, for the views' info.json")
    parser.add_argument("--out", type=Path, default=Path("/tmp/morphid-learning-curve"))
    parser.add_argument("--plot", type=Path, help="the curve's plot (docs/img/learning_curve.png in docs/results.md)")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument(
        "--include",
        type=Path,
        action="append",
        default=[],
        help="an earlier run's --json whose rows the plot shows too (same held-out robots)",
    )
    parser.add_argument("--nominal", type=Path, help="the nominal held-out set's run (default: --dataset)")
    parser.add_argument("--changed", type=Path, help="a randomised run whose first shards are a changed test set")
    parser.add_argument(
        "--changed-held-out-shards", type=int, help="the changed set's shards (default: --held-out-shards)"
    )
    parser.add_argument("--world-plot", type=Path, help="accuracy against the drawn contact friction, every model")
    parser.add_argument(
        "--reuse-models",
        action="store_true",
        help="score a model --out already holds under the point's name instead of training it again "
        "(to score an earlier run's models on a --changed set)",
    )
    parser.add_argument(
        "--sensors", type=SensorModel.model_validate_json, default=CHANGED_SENSORS, help="the changed set's sensors"
    )
    args = parser.parse_args()
    held_shards = args.held_out_shards
    changed_shards = args.changed_held_out_shards or held_shards
    held = view(args.nominal or args.dataset, range(held_shards), args.out / "held-out", args.seed)
    changed = args.changed and view(args.changed, range(changed_shards), args.out / "held-out-changed", args.seed)
    friction = drawn_friction(args.changed) if args.changed else {}
    trains_on_changed = args.changed is not None and args.dataset.resolve() == args.changed.resolve()
    first_training_shard = changed_shards if trains_on_changed else held_shards
    per_shard = (changed if trains_on_changed else held).info.generation.shard_size
    rows, earlier = [], [row for path in args.include for row in json.loads(path.read_text())]
    print(f"held out: {held.info.counts.robots} robots ({held.info.counts.trials} trials)", flush=True)
    for size in (int(s) for s in args.sizes.split(",") if s):  # --sizes "": only plot the --include rows
        shards = range(first_training_shard, first_training_shard + -(-size // per_shard))
        if not (args.dataset / "data" / shard_name(shards[-1])).exists():
            print(f"{size}: shard {shard_name(shards[-1])} is not written yet; stopping here", flush=True)
            break
        prefix = view(args.dataset, shards, args.out / f"train-{size}", args.seed)
        for model in args.models.split(","):
            start = time.perf_counter()
            config = train_config(model, prefix, args.out / "models", args)
            registry = ModelRegistry(config.registry)
            reuse = args.reuse_models and config.model_name in registry.names()
            registered = registry.get(config.model_name) if reuse else run_training(config)
            heldout = evaluate_model(registered, held).robots
            card = registered.card
            row = {
                "model": model,
                "trained_on": "randomised" if trains_on_changed else "nominal",
                "train_robots": prefix.info.counts.robots,
                "test_robots": heldout.count,
                "leg_acc": heldout.leg_acc,
                "jnt_acc_mean": heldout.jnt_acc_mean,
                "jnt_acc": heldout.jnt_acc,
                "tot_acc": heldout.tot_acc,
                "exact_rate": heldout.exact_rate,
                "err_dist": heldout.err_dist_mean_all,
                "train_leg_acc": card.metrics["train_robots"]["leg_acc"],
                "train_jnt_acc_mean": card.metrics["train_robots"]["jnt_acc_mean"],
                "stopped": card.training.stopped,
                "epochs": args.epochs,
                "dropout": args.dropout,
                "weight_decay": args.weight_decay,
                "seconds": time.perf_counter() - start,
                **(changed_scores(registered, changed, args.sensors, friction) if changed else {}),
            }
            rows.append(row)
            print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
            if args.json:
                args.json.write_text(json.dumps(rows, indent=1))
    if args.plot:
        plot(earlier + rows, args.plot)
        print(f"plot: {args.plot}")
    if args.world_plot:
        world_plot(earlier + rows, args.world_plot)
        print(f"world plot: {args.world_plot}")


if __name__ == "__main__":
    main()
