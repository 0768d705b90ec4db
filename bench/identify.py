"""identify against noise, with and without absolute height, beside a classifier.

    .venv/bin/python bench/identify.py --dataset DIR [--robots 100] [--seed S]
        [--levels 0,0.5,1,2,4] [--unknown-ground-levels 0,1] [--model NAME --home DIR]
        [--skip-shards 0] [--shards N] [--plot docs/img/identify.png] [--json out.json] [--reuse out.json]
    .venv/bin/python bench/identify.py --world all [--robots 100] [--seed S] [--workers 2] [--json out.json]
    .venv/bin/python bench/identify.py --no-position [--robots 100] [--seed S] [--json out.json]
        [--recording NAME ...]
    .venv/bin/python bench/identify.py --logs [--robots 100] [--seed S] [--workers 2] [--json out.json]
    .venv/bin/python bench/identify.py --audit [--robots 20] [--trials 3] [--departures NAMES] [--seed S]
        [--workers 2] [--json out.json] [--plot docs/img/identify_audit.png]

--logs (bench/identify_logs.py) makes each robot's own logs (its rates, stamps, names,
mounts) from a trial recorded at every physics step, writes them as ROS 2 bags and
identifies them read back through a stream map, on the camera path and the IMU path.

--audit (bench/identify_audit.py) applies departures the world model does not cover to the
same logs, each at sizes from small to large, and counts exact, certified and certified
wrong answers at each.

--no-position (bench/identify_proprioception.py) draws robots the same way and identifies
each from its roll, pitch and joints alone, beside the camera case on the same robots.

--world (a comma-separated list of bench/identify_worlds.py's classes, or "all") needs no
dataset: it draws robots with morphid's sampling and babbles each in every class's world
(friction, masses, motors, encoder offsets, latency, drift, all at once, and a departure
the world model does not cover), then identifies them as a user with a real robot would:
camera noise, 1 deg encoder offsets and 1 cm of drift declared, the time offset estimated.

Draws --robots robots at random (seed drawn and printed unless given) from the dataset's
shards (a committed dataset or a folder of shards still being written), takes each one's
first trial, and identifies it at each noise level: multiples of a tracking camera's and
motor encoders' noise (2 mm, 0.5 deg, 0.1 deg; schemas.noise). Prints, per level, the exact
robot rate, how many answers were certified and how many certified answers were wrong,
CPU seconds, and the replay errors of the true code and of the best-ranked wrong code (what
the certification threshold has to separate). --model adds the classifier on the same noisy
trials.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

# CPU seconds are one core's: OpenBLAS's threads would spin on the second core and count there
os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("OPENBLAS_NUM_THREADS", "1")
import numpy as np
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from morphid.schemas.dataset_format import RAW_COLUMNS, column_array
from morphid.schemas.dataset_legacy import with_derived_columns
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.model_inputs import trial_inputs
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel, add_noise
from morphid.services.identification import features_prior
from morphid.workers.identify import Trial, identify
from morphid.workers.identify.camera_search import ranked_codes
from morphid.workers.identify.replay import replay_error
from morphid.workers.sim import PhysicsSession

CAMERA = NoiseModel.camera_and_encoders()


@dataclass
class Robot:
    code: str
    trial: Trial


def scaled(level: float) -> NoiseModel:
    return NoiseModel(
        position_std_m=level * CAMERA.position_std_m,
        orientation_std_rad=level * CAMERA.orientation_std_rad,
        joint_std_rad=level * CAMERA.joint_std_rad,
    )


def draw_robots(folder: Path, count: int, seed: int, skip_shards: int, shards_drawn_from: int) -> list[Robot]:
    """`count` distinct robots' first trials, drawn uniformly over the first
    `shards_drawn_from` shards on disk (a run may still be writing more)."""
    shards = sorted((folder / "data").glob("shard-*.parquet"))[skip_shards:shards_drawn_from]
    rows = [(path, r) for path in shards for r in range(0, pq.read_metadata(path).num_rows)]
    rng = np.random.default_rng(seed)
    robots, seen = [], set()
    for index in rng.permutation(len(rows)):
        path, row = rows[index]
        table = with_derived_columns(pq.read_table(path).slice(row, 1))
        code = table.column("code")[0].as_py()
        if code in seen:
            continue
        seen.add(code)
        robots.append(Robot(code, Trial(*(column_array(table, n)[0].astype(np.float64) for n in RAW_COLUMNS))))
        if len(robots) == count:
            break
    return robots


def observed(robot: Robot, noise: NoiseModel, rng: np.random.Generator) -> Trial:
    t = robot.trial
    return Trial(t.targets, *add_noise(t.base_position, t.base_orientation, t.joint_positions, noise, rng))


def nearest_wrong_error(
    session: PhysicsSession, trial: Trial, true_code: str, legs, settings: IdentifySettings
) -> float:
    """Replay error of the best-ranked code that is not the truth: what the replay
    evidence must refuse."""
    for code, ground in ranked_codes(legs, None):
        if str(code) != true_code:
            return replay_error(session, code, trial.lowered(ground), settings.replay_substeps, settings.noise)
    return float("inf")


def noisy_trials(robots: list[Robot], level: float, known_ground: bool, seed: int) -> list[Trial]:
    """The robots' trials as seen at this noise level; the same draws for identify and
    the classifier. An unknown ground lifts the frame: it is not the simulator's."""
    rng = np.random.default_rng([seed, int(level * 1000), not known_ground])
    lift = np.array([0.0, 0.0, 0.0 if known_ground else 0.25])
    return [
        Trial(t.targets, t.base_position + lift, t.base_orientation, t.joint_positions)
        for t in (observed(robot, scaled(level), rng) for robot in robots)
    ]


def _inputs(trial: Trial) -> np.ndarray:
    return trial_inputs(*(np.asarray(getattr(trial, n), np.float32)[None] for n in RAW_COLUMNS))


def classifier_level(robots: list[Robot], level: float, seed: int, predictor) -> dict:
    exact = leg_right = joints_right = 0
    for robot, trial in zip(robots, noisy_trials(robots, level, True, seed)):
        answer = predictor.predict_robot(_inputs(trial))
        truth = RobotCode.parse(robot.code).labels
        exact += answer.code == robot.code
        leg_right += answer.labels.leg == truth.leg
        joints_right += sum(a == b for a, b in zip(answer.labels.joints, truth.joints))
    n = len(robots)
    return {
        "classifier_exact": exact / n,
        "classifier_leg_acc": leg_right / n,
        "classifier_jnt_acc": joints_right / (6 * n),
    }


def run_level(
    session: PhysicsSession, robots: list[Robot], level: float, ground: float | None, seed: int, prior_model=None
) -> dict:
    """identify on every robot at this noise; with prior_model, its probabilities order the candidates."""
    noise = scaled(level)
    settings = IdentifySettings(noise=noise, ground_height_m=ground, dynamics="simulator", max_time_offset_s=0.0)
    exact = certified = wrong_certified = 0
    seconds, kinematic, true_errors, wrong_errors = [], [], [], []
    for robot, trial in zip(robots, noisy_trials(robots, level, ground is not None, seed)):
        start = time.process_time()
        prior = None if prior_model is None else features_prior(prior_model, _inputs(trial))
        prior_s = time.process_time() - start
        result = identify(session, [trial], settings, prior)
        right = str(result.code) == robot.code
        exact += right
        certified += result.certified
        wrong_certified += result.certified and not right
        seconds.append(prior_s + result.seconds)
        kinematic.append(result.kinematic_s)
        fitted = result.legs[0][0].ground_m
        true_errors.append(
            result.replay_error
            if right
            else replay_error(
                session, RobotCode.parse(robot.code), trial.lowered(fitted), settings.replay_substeps, noise
            )
        )
        wrong_errors.append(nearest_wrong_error(session, trial, robot.code, result.search.legs, settings))
    n = len(robots)
    out = {
        "level": level,
        "ground": ("known" if ground is not None else "unknown") + ("+prior" if prior_model else ""),
        "robots": n,
        "exact": exact / n,
        "certified": certified / n,
        "wrong_certified": wrong_certified,
        "seconds_p50": float(np.median(seconds)),
        "kinematic_s_p50": float(np.median(kinematic)),
        "true_error_p50": float(np.median(true_errors)),
        "true_error_p95": float(np.quantile(true_errors, 0.95)),
        "true_error_max": float(np.max(true_errors)),
        "wrong_error_min": float(np.min(wrong_errors)),
        "wrong_error_p05": float(np.quantile(wrong_errors, 0.05)),
        "true_errors": [float(e) for e in true_errors],
        "wrong_errors": [float(e) for e in wrong_errors],
    }
    return out


def plot(rows: list[dict], path: Path, model: str | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = sorted({r["level"] for r in rows})
    where = {level: i for i, level in enumerate(levels)}  # evenly spaced: the levels double
    fig, ax = plt.subplots(figsize=(10.5, 4.4))
    for ground, style in (("known", "-"), ("unknown", "--"), ("known+prior", ":")):
        part = [r for r in rows if r["ground"] == ground]
        if part:
            x = [where[r["level"]] for r in part]
            ax.plot(
                x, [r["exact"] for r in part], "o" + style, color="C0", label=f"identify, exact robot ({ground} ground)"
            )
            if ground == "known":
                for xi, r in zip(x, part):
                    ax.annotate(
                        f"{r['exact']:.2f}",
                        (xi, r["exact"]),
                        textcoords="offset points",
                        xytext=(0, 6),
                        ha="center",
                        fontsize=7,
                    )
            ax.plot(
                x,
                [r["certified"] for r in part],
                "s" + style,
                color="C2",
                alpha=0.7,
                label=f"identify, certified ({ground} ground)",
            )
    part = [r for r in rows if "classifier_exact" in r]
    if part:
        x = [where[r["level"]] for r in part]
        ax.plot(x, [r["classifier_leg_acc"] for r in part], "^-", color="C3", label=f"{model}: Leg-Acc")
        ax.plot(x, [r["classifier_jnt_acc"] for r in part], "v:", color="C3", label=f"{model}: Jnt-Acc")
        ax.plot(x, [r["classifier_exact"] for r in part], "x-", color="C3", alpha=0.6, label=f"{model}: exact robot")
    if 1.0 in where:
        ax.axvline(where[1.0], color="grey", lw=0.8, ls=":")
        ax.text(where[1.0] + 0.05, 0.45, "camera + encoders\n2 mm, 0.5°, 0.1°", fontsize=8, color="grey")
    ax.set_xticks(range(len(levels)), [f"{level:g}x" for level in levels])
    ax.set_xlabel("noise, multiples of (2 mm, 0.5°, 0.1°) per frame")
    ax.set_ylabel("fraction of robots")
    ax.set_ylim(-0.02, 1.05)
    ax.set_title(f"identify from one trial, {rows[0]['robots']} robots")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--dataset", type=Path, help="the robots of the noise levels (not with --world)")
    parser.add_argument("--world", help="classes of bench/identify_worlds.py, comma-separated, or 'all'")
    parser.add_argument("--workers", type=int, default=2, help="processes for --world and --logs")
    parser.add_argument(
        "--no-position", action="store_true", help="identify from orientation and joints alone (no dataset)"
    )
    parser.add_argument(
        "--logs", action="store_true", help="a robot's own logs, written as bags and read back (no dataset)"
    )
    parser.add_argument(
        "--audit",
        action="store_true",
        help="departures the model does not cover, each swept over its size, on a robot's own logs (no dataset)",
    )
    parser.add_argument("--trials", type=int, default=1, help="with --audit: trials per recording")
    parser.add_argument(
        "--departures", help="with --audit: only the departures whose names contain one of these (comma-separated)"
    )
    parser.add_argument(
        "--recording",
        action="append",
        help="with --no-position: only this row (repeat for more); the noise each row draws is unchanged",
    )
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--levels", default="0,0.5,1,2,4")
    parser.add_argument("--unknown-ground-levels", default="0,1")
    parser.add_argument(
        "--skip-shards", type=int, default=0, help="leave out the first shards (e.g. those used while tuning)"
    )
    parser.add_argument(
        "--shards", type=int, help="draw from the first N shards only (default: all on disk; give it to rerun)"
    )
    parser.add_argument("--model", help="a registered classifier to run on the same trials")
    parser.add_argument("--home", type=Path, help="MORPHID_HOME holding models/")
    parser.add_argument("--plot", type=Path, help="where to draw the figure (e.g. docs/img/identify.png)")
    parser.add_argument("--json", type=Path)
    parser.add_argument(
        "--prior-levels",
        default="",
        help="with --model: also identify at these levels with its probabilities as the prior",
    )
    parser.add_argument(
        "--reuse",
        type=Path,
        help="identify rows of an earlier --json run (same seed and robots): only add the classifier",
    )
    args = parser.parse_args()
    seed = args.seed if args.seed is not None else int.from_bytes(os.urandom(4), "little")
    print(f"seed {seed}", flush=True)
    if args.no_position:
        from bench.identify_proprioception import main_no_position

        main_no_position(args.robots, seed, args.json, args.recording)
        return
    if args.audit:
        from bench.identify_audit import main_audit

        main_audit(args.robots, seed, args.workers, args.json, args.plot, args.trials, args.departures)
        return
    if args.logs:
        from bench.identify_logs import main_logs

        main_logs(args.robots, seed, args.workers, args.json)
        return
    if args.world:
        from bench.identify_worlds import main_worlds

        main_worlds(args.world, args.robots, seed, args.workers, args.json)
        return
    if args.dataset is None:
        parser.error("--dataset is needed without --world")
    shards = args.shards or len(list((args.dataset / "data").glob("shard-*.parquet")))
    print(f"robots drawn from shards {args.skip_shards}..{shards - 1}", flush=True)
    robots = draw_robots(args.dataset, args.robots, seed, args.skip_shards, shards)
    predictor = None
    if args.model:
        from morphid.trainer.predict import Predictor
        from morphid.trainer.registry import ModelRegistry

        predictor = Predictor.load(ModelRegistry(args.home / "models").get(args.model).path)
    levels = [(float(v), 0.0) for v in args.levels.split(",")] + [
        (float(v), None) for v in args.unknown_ground_levels.split(",") if v
    ]
    rows = json.loads(args.reuse.read_text())["rows"] if args.reuse else []
    print(
        f"{'noise':>6} {'ground':>8} {'exact':>6} {'cert':>6} {'wrong+cert':>10} {'p50 s':>6} {'kin s':>6} "
        f"{'true err p50/p95/max':>22} {'wrong err min/p05':>18}"
    )
    with PhysicsSession() as session:
        for level, ground in levels if not args.reuse else []:
            start = time.perf_counter()
            r = run_level(session, robots, level, ground, seed)
            rows.append(r)
            print(
                f"{level:>6.2f} {r['ground']:>8} {r['exact']:>6.2f} {r['certified']:>6.2f} {r['wrong_certified']:>10d} "
                f"{r['seconds_p50']:>6.2f} {r['kinematic_s_p50']:>6.2f} "
                f"{r['true_error_p50']:>7.2f}/{r['true_error_p95']:.2f}/{r['true_error_max']:.2f} "
                f"{r['wrong_error_min']:>9.2f}/{r['wrong_error_p05']:.2f}  ({time.perf_counter() - start:.0f} s)",
                flush=True,
            )
    with PhysicsSession() as session:
        for level in (float(v) for v in args.prior_levels.split(",") if v and predictor is not None):
            r = run_level(session, robots, level, 0.0, seed, predictor)
            rows.append(r)
            print(
                f"{level:>6.2f} {r['ground']:>8} {r['exact']:>6.2f} {r['certified']:>6.2f} {r['wrong_certified']:>10d}",
                flush=True,
            )
    for r in rows if predictor is not None else []:
        if r["ground"] == "known" and "classifier_exact" not in r:
            r |= classifier_level(robots, r["level"], seed, predictor)
            print(
                f"{r['level']:>6.2f} {args.model}: exact {r['classifier_exact']:.2f}, Leg-Acc {r['classifier_leg_acc']:.2f}, "
                f"Jnt-Acc {r['classifier_jnt_acc']:.3f}",
                flush=True,
            )
    if args.plot:
        plot(rows, args.plot, args.model)
        print(f"plot: {args.plot}")
    if args.json:
        args.json.write_text(json.dumps({"seed": seed, "shards": shards, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
