"""How many robots the paper's accuracy needs: a power law fitted to a learning curve.

    .venv/bin/python bench/learning_curve_fit.py --rows ROWS.json [--rows MORE.json ...]
        --model NAME [--from-robots 400] [--at 4600] [--seconds-per-robot 2.89] [--boot 2000]
        [--plot PNG] [--json OUT]

Each metric's error (1 - accuracy) is fitted as a n^-b in the training robots n, by least
squares on log error against log n, on the points from --from-robots on (below it the
curve is still leaving chance, not yet on the power law). The uncertainty is a bootstrap of
the fit: the fitted accuracies redrawn from their binomial spread (Leg-Acc over the
held-out robots, Jnt-Acc over their six joints each, treated as independent, which
understates it) and the fit's own residuals resampled onto them, so a curve that bends
away from a line on the log-log plot widens the interval. The robots for the paper's figures are where the fitted error
reaches the paper's; the cluster time is those robots at --seconds-per-robot of one core
(2 trials, docs/benchmarks.md) on 64, 256 and 512 cores.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from morphid.schemas.constants import NUM_JOINT_HEADS, PAPER_JNT_ACC_MEAN, PAPER_LEG_ACC, PAPER_TRAIN_ROBOTS

METRICS = (("leg_acc", "Leg-Acc", PAPER_LEG_ACC["OM"], 1), ("jnt_acc_mean", "Jnt-Acc", PAPER_JNT_ACC_MEAN["OM"], 6))
CLUSTER_CORES = (64, 256, 512)
PLOT_LIMIT = 1e7  # robots; the plot stops here, however far a fit runs
EXTRAPOLATION_LIMIT = 10  # beyond 10x the largest measured n a fitted exponent is a guess
assert METRICS[1][3] == NUM_JOINT_HEADS


def fit_power_law(robots: np.ndarray, error: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(log a, b, residuals) of log error = log a - b log n."""
    design = np.stack([np.ones_like(robots), -np.log(robots)], axis=1)
    coefficients, *_ = np.linalg.lstsq(design, np.log(error), rcond=None)
    return float(coefficients[0]), float(coefficients[1]), np.log(error) - design @ coefficients


def robots_for(log_a: float, b: float, error: float) -> float:
    """n where a n^-b = error (inf when the curve does not fall)."""
    return float(np.exp((log_a - np.log(error)) / b)) if b > 0 else float("inf")


def bootstrap(
    robots: np.ndarray, accuracy: np.ndarray, answers: np.ndarray, target: float, draws: int, seed: int
) -> np.ndarray:
    """Robots needed for `target` under `draws` redrawn curves: the fitted curve's
    accuracies drawn binomially over the held-out answers, times a resampled residual."""
    rng = np.random.default_rng(seed)
    log_a, b, residuals = fit_power_law(robots, 1 - accuracy)
    fitted_error = np.exp(log_a - b * np.log(robots))
    needed = np.empty(draws)
    for k in range(draws):
        error = 1 - rng.binomial(answers, 1 - fitted_error) / answers
        error = np.clip(error, 1e-6, 1) * np.exp(rng.choice(residuals, len(robots)))
        needed[k] = robots_for(*fit_power_law(robots, error)[:2], 1 - target)
    return needed


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rows", type=Path, action="append", required=True, help="bench/learning_curve.py --json rows")
    parser.add_argument("--model", required=True)
    parser.add_argument("--from-robots", type=int, default=400, help="the smallest training set the fit reads")
    parser.add_argument("--seconds-per-robot", type=float, default=2.89, help="one core, the run's trials")
    parser.add_argument("--at", type=int, default=4600, help="also print the fitted accuracy at this many robots")
    parser.add_argument("--boot", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plot", type=Path)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    rows = [r for path in args.rows for r in json.loads(path.read_text()) if r["model"] == args.model]
    rows = sorted((r for r in rows if r["train_robots"] >= args.from_robots), key=lambda r: r["train_robots"])
    if len(rows) < 3:
        raise SystemExit(f"{args.model}: {len(rows)} points from {args.from_robots} robots on; a fit needs 3")
    robots = np.array([r["train_robots"] for r in rows], float)
    print(f"{args.model}: {len(rows)} points, {robots[0]:.0f}-{robots[-1]:.0f} training robots")
    results = []
    for key, label, target, per_robot in METRICS:
        accuracy = np.array([r[key] for r in rows])
        answers = np.array([r["test_robots"] * per_robot for r in rows])
        log_a, b, _ = fit_power_law(robots, 1 - accuracy)
        needed = robots_for(log_a, b, 1 - target)
        low, high = np.percentile(bootstrap(robots, accuracy, answers, target, args.boot, args.seed), [5, 95])
        hours = {cores: needed * args.seconds_per_robot / 3600 / cores for cores in CLUSTER_CORES}
        results.append(
            {
                "metric": label,
                "target": target,
                "exponent": b,
                "accuracy_at": {args.at: 1 - math.exp(log_a) * args.at**-b},
                "robots": needed,
                "robots_90": [low, high],
                "extrapolation": needed / robots[-1],
                "core_hours": needed * args.seconds_per_robot / 3600,
                "wall_hours": hours,
            }
        )
        trust = "inside" if needed <= EXTRAPOLATION_LIMIT * robots[-1] else "beyond"
        print(
            f"{label}: error ~ n^-{b:.3f}, {1 - math.exp(log_a) * args.at**-b:.3f} at {args.at:,} robots; "
            f"{target} at {needed:,.0f} robots (90%: {low:,.0f}-{high:,.0f}), "
            f"{needed / robots[-1]:.0f}x the largest point ({trust} {EXTRAPOLATION_LIMIT}x); "
            f"{needed * args.seconds_per_robot / 3600:,.0f} core-hours: "
            + ", ".join(f"{h:,.1f} h on {c}" for c, h in hours.items())
        )
    if args.json:
        args.json.write_text(json.dumps({"model": args.model, "points": rows, "fits": results}, indent=1))
    if args.plot:
        plot(rows, results, args.plot)
        print(f"plot: {args.plot}")


def plot(rows: list[dict], results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robots = np.array([r["train_robots"] for r in rows], float)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, (key, label, target, _), fit in zip(axes, METRICS, results):
        error = 1 - np.array([r[key] for r in rows])
        log_a, b, _ = fit_power_law(robots, error)
        right = min(max(PAPER_TRAIN_ROBOTS, fit["robots_90"][1]) * 1.2, PLOT_LIMIT)
        span = np.geomspace(robots[0], right, 100)
        ax.loglog(robots, error, "o", color="C0", label=f"held-out error, {rows[0]['model']}")
        ax.loglog(span, np.exp(log_a) * span**-b, "-", color="C0", lw=1, label=f"fit a n^-{b:.2f}")
        ax.axhline(1 - target, color="k", ls=":", lw=1, label=f"paper OM {label} {target}")
        ax.axvspan(*np.minimum(fit["robots_90"], right), color="C1", alpha=0.2, label="robots needed, 90% band")
        ax.axvline(PAPER_TRAIN_ROBOTS, color="grey", ls="--", lw=1, label=f"paper's {PAPER_TRAIN_ROBOTS:,} robots")
        ax.set_title(f"1 - {label}", fontsize=10)
        ax.set_xlabel("training robots")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
