"""The evaluation report: report.json for machines, report.md in the paper's Table I
layout with our numbers beside the published ones, and the figures it links. Both also
put the training robots' metrics beside the held-out ones (how much the model learnt
against how much of it generalises) and say how and why training stopped."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from morphid.schemas.constants import (
    NUM_JOINT_HEADS,
    PAPER_ERR_DIST_MEAN,
    PAPER_ERR_DIST_MEAN_ALL,
    PAPER_ERR_DIST_STD,
    PAPER_JNT_ACC,
    PAPER_JNT_ACC_MEAN,
    PAPER_LEG_ACC,
    PAPER_TEST_ROBOTS,
    RELEASE_EXACT_RATE,
    RELEASE_LEG_ACC_UNORDERED,
    RELEASE_TOT_ACC,
)
from morphid.schemas.morphology import LEG_PAIRS
from morphid.trainer.checkpoint import ALL_EPOCHS, EARLY_STOPPING
from morphid.trainer.evaluation import Evaluation
from morphid.trainer.metrics import Metrics
from morphid.trainer.plots import accuracy_bars, confusion_plot, learning_curves
from morphid.trainer.registry import ModelCard

REPORT_JSON, REPORT_MD = "report.json", "report.md"
FIGURES = {"accuracy": "accuracy.png", "leg_confusion": "leg_confusion.png", "learning_curves": "learning_curves.png"}
_MISSING = "-"


def write_report(
    folder: Path,
    evaluation: Evaluation,
    card: ModelCard,
    history: Sequence[Mapping[str, float]],
    extra_figures: Mapping[str, str] | None = None,
) -> Path:
    """report.json, report.md and the figures into `folder`; `extra_figures` (title ->
    file name in the folder, e.g. the services' render gallery) are linked as well."""
    folder.mkdir(parents=True, exist_ok=True)
    label = card.architecture.label
    accuracy_bars(
        {f"{card.name} v{card.version}": (label, evaluation.windows)},
        folder / FIGURES["accuracy"],
        f"{card.name} v{card.version} on {evaluation.robots.count} held-out robots' windows, beside the paper",
    )
    confusion_plot(evaluation.leg_confusion, folder / FIGURES["leg_confusion"])
    learning_curves(history, folder / FIGURES["learning_curves"], card.training.best_epoch)
    figures = {**FIGURES, **(extra_figures or {})}
    report = {
        "model": {
            "name": card.name,
            "version": card.version,
            "architecture": card.architecture.model_dump(),
            "trained_on": card.dataset.model_dump(),
            "split": card.split.model_dump(),
        },
        "evaluation": evaluation.to_dict(),
        "training": training_summary(card),
        "paper": _paper(label),
        "figures": figures,
    }
    (folder / REPORT_JSON).write_text(json.dumps(report, indent=2))
    (folder / REPORT_MD).write_text(_markdown(evaluation, card, figures))
    return folder / REPORT_MD


def training_summary(card: ModelCard) -> dict:
    """How the run ended and how well the model fits the robots it trained on (None
    where the card predates them): report.json's "training"."""
    training, config = card.training, card.training.config
    return {
        "stopped": training.stopped,
        "stop_summary": stop_summary(card),
        "epochs_run": training.epochs_run,
        "epochs": config.get("epochs"),
        "best_epoch": training.best_epoch,
        "patience": config.get("patience"),
        "restore_best": config.get("restore_best"),
        "train_windows": card.metrics.get("train_windows"),
        "train_robots": card.metrics.get("train_robots"),
    }


MONITOR_WORDS = {"val_loss": "validation loss", "val_tot_acc": "validation accuracy (7 heads)"}


def stop_summary(card: ModelCard) -> str:
    """One sentence: why training stopped, and which epoch's weights were registered."""
    training, config = card.training, card.training.config
    run, best, patience = training.epochs_run, training.best_epoch, config.get("patience")
    metric = MONITOR_WORDS[config.get("monitor", "val_loss")]
    if training.stopped == EARLY_STOPPING:
        why = (
            f"stopped early after epoch {run} of {config.get('epochs')}: no better {metric} in the "
            f"{run - best} epochs since epoch {best} (patience {patience})"
        )
    elif training.stopped == ALL_EPOCHS:
        why = f"ran all {run} epochs (best {metric} at epoch {best})"
    else:
        why = f"ran {run} epochs (best {metric} at epoch {best})"
    kept = best if config.get("restore_best", True) and best else run
    return f"{why}; registered the weights of epoch {kept}"


def _paper(label: str) -> dict:
    return {
        "model": label,
        "test_robots": PAPER_TEST_ROBOTS,
        "leg_acc": PAPER_LEG_ACC.get(label),
        "jnt_acc": PAPER_JNT_ACC.get(label),
        "jnt_acc_mean": PAPER_JNT_ACC_MEAN.get(label),
        "err_dist_mean": PAPER_ERR_DIST_MEAN.get(label),
        "err_dist_mean_all": PAPER_ERR_DIST_MEAN_ALL.get(label),
        "err_dist_std": PAPER_ERR_DIST_STD.get(label),
        "release_best_run": {
            "tot_acc": RELEASE_TOT_ACC,
            "exact_rate": RELEASE_EXACT_RATE,
            "leg_acc_unordered": RELEASE_LEG_ACC_UNORDERED,
        },
    }


def _markdown(evaluation: Evaluation, card: ModelCard, figures: Mapping[str, str]) -> str:
    label, w, r = card.architecture.label, evaluation.windows, evaluation.robots
    per_robot = f"{evaluation.windows_per_robot:.3g}"
    lines = [
        f"# {card.name} v{card.version} ({label}, H = {card.architecture.width}) on {evaluation.dataset_id}",
        "",
        f"Held-out robots: {r.count} ({w.count} windows of {card.features.window} x {len(card.features.names)}, "
        f"{per_robot} per robot), never seen in training or validation. Trained on {card.dataset.id} "
        f"(sha256 {card.dataset.sha256[:12]}), split seed {card.split.seed}; training "
        f"{stop_summary(card)}. The paper tested on {PAPER_TEST_ROBOTS:,} robots.",
        "",
        "## Summary",
        "",
        f"| metric | ours, per window | ours, per robot ({per_robot} windows combined) | paper {label} | release best run |",
        "|---|---|---|---|---|",
        _row("Leg-Acc (30 ordered)", w.leg_acc, r.leg_acc, PAPER_LEG_ACC.get(label), None),
        _row("Leg-Acc (15 unordered)", w.leg_acc_unordered, r.leg_acc_unordered, None, RELEASE_LEG_ACC_UNORDERED),
        _row("Jnt-Acc mean", w.jnt_acc_mean, r.jnt_acc_mean, PAPER_JNT_ACC_MEAN.get(label), None),
        _row("Tot-Acc (7 heads)", w.tot_acc, r.tot_acc, None, RELEASE_TOT_ACC),
        _row("Exact robot (7 of 7)", w.exact_rate, r.exact_rate, None, RELEASE_EXACT_RATE),
        _row("Err-Dist mean", w.err_dist_mean_all, r.err_dist_mean_all, PAPER_ERR_DIST_MEAN_ALL.get(label), None),
        "",
        *_training_rows(card, evaluation),
        "## Table I: joint heads, per window",
        "",
        "Jnt 1 and 4 are inner joints, 2 and 5 middle, 3 and 6 outer. Err-Dist is the circular distance d / 6.",
        "",
        "| | | " + " | ".join(f"Jnt {k}" for k in range(1, NUM_JOINT_HEADS + 1)) + " |",
        "|---|---|" + "---|" * NUM_JOINT_HEADS,
        *_table_i_rows("Acc Mean", label, w.jnt_acc, PAPER_JNT_ACC.get(label)),
        *_table_i_rows("Err-Dist Mean", label, w.err_dist_mean, PAPER_ERR_DIST_MEAN.get(label)),
        *_table_i_rows("Err-Dist Std.", label, w.err_dist_std, PAPER_ERR_DIST_STD.get(label)),
        "",
        "## Leg pattern accuracy per class, per window",
        "",
        "| class | faces (leg 1, leg 2) | windows | Leg-Acc |",
        "|---|---|---|---|",
        *(
            f"| {k} | {a}, {b} | {n} | {_fmt(acc)} |"
            for k, ((a, b), n, acc) in enumerate(zip(LEG_PAIRS, w.leg_class_count, w.leg_class_acc))
            if n
        ),
        "",
        "## Figures",
        "",
        *(f"![{title}]({name})" for title, name in figures.items()),
        "",
    ]
    return "\n".join(lines)


def _training_rows(card: ModelCard, evaluation: Evaluation) -> list[str]:
    """The training robots beside the held-out ones: what the model fits against what
    generalises. Empty for a card that predates the training robots' metrics."""
    if "train_robots" not in card.metrics or "train_windows" not in card.metrics:
        return []
    tw, tr = Metrics.from_dict(card.metrics["train_windows"]), Metrics.from_dict(card.metrics["train_robots"])
    w, r = evaluation.windows, evaluation.robots
    return [
        "## Training robots beside held-out robots",
        "",
        f"The same metrics on the {tr.count} robots the model trained on ({card.dataset.id}, "
        f"{tw.count} windows) and on the {r.count} held-out robots: a model that fits its training "
        "robots but not the held-out ones has learnt them, not the family.",
        "",
        "| metric | training, per window | held-out, per window | training, per robot | held-out, per robot |",
        "|---|---|---|---|---|",
        *(
            _row(name, getattr(tw, field), getattr(w, field), getattr(tr, field), getattr(r, field))
            for name, field in _TRAINING_ROWS
        ),
        "",
    ]


_TRAINING_ROWS = (
    ("Leg-Acc (30 ordered)", "leg_acc"),
    ("Leg-Acc (15 unordered)", "leg_acc_unordered"),
    ("Jnt-Acc mean", "jnt_acc_mean"),
    ("Tot-Acc (7 heads)", "tot_acc"),
    ("Exact robot (7 of 7)", "exact_rate"),
    ("Err-Dist mean", "err_dist_mean_all"),
)


def _table_i_rows(metric: str, label: str, ours: Sequence[float], paper: Sequence[float] | None) -> list[str]:
    return [
        f"| **{metric}** | ours ({label}) | " + " | ".join(_fmt(v) for v in ours) + " |",
        f"| | paper {label} | " + " | ".join(_fmt(v) for v in (paper or [None] * NUM_JOINT_HEADS)) + " |",
    ]


def _row(name: str, *values: float | None) -> str:
    return f"| {name} | " + " | ".join(_fmt(v) for v in values) + " |"


def _fmt(value: float | None) -> str:
    return _MISSING if value is None else f"{value:.3f}"


def summary_line(metrics: Metrics) -> str:
    """One line of the headline numbers, for CLIs and logs."""
    return (
        f"Leg-Acc {metrics.leg_acc:.3f} (15-class {metrics.leg_acc_unordered:.3f}), Jnt-Acc {metrics.jnt_acc_mean:.3f}, "
        f"Tot-Acc {metrics.tot_acc:.3f}, exact {metrics.exact_rate:.3f}, Err-Dist {metrics.err_dist_mean_all:.3f}"
    )
