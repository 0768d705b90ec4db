"""identify on departures its model does not cover, each swept from small to large: bench/identify.py --audit.

A certificate is a promise that holds where its model does; a real robot's recording
departs from it in ways nobody wrote down. Each robot here babbles one trial (or --trials) in a world of
its own and is logged as bench/identify.py --logs logs it (tests.robot_logs); then each
departure is applied to those logs at each of its sizes, and identify reads them back
through the stream map with the declared settings of its path:

- camera: clock gaining (fitted up to 1%, beyond refused), clock jumping mid-trial, mount declared wrong, more
  noise than declared, stale frames (the camera holds its last pose), a world tilted
  against gravity, one joint's encoder gain wrong, one joint's encoder offset undeclared,
  joint states stale (held);
- imu: one joint's encoder offset undeclared, the IMU's tilt wandering over the trial, the
  IMU mounted tilted and declared level, the IMU late past the search's reach;
- either: the noise smoothed over time (a tracker's or an attitude filter's), each frame's
  error at the declared size but remembering the frames before.

The dangerous size is the one just small enough to pass the consistency checks, so every
size is one row: exact, certified, certified and wrong, and the margin of the best wrong
answer that passed them (how close a wrong certificate came). Prints the table, writes the
rows as JSON and a plot where told.
"""

from __future__ import annotations

import functools
import json
import math
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.model_inputs import JOINT_NAMES
from morphid.schemas.seeding import Purpose, rng_for
from morphid.workers.physics_rate import PhysicsTrace
from morphid.workers.sim import PhysicsSession
from scipy.spatial.transform import Rotation

from bench.identify_logs import CAMERA, IMU, Job, identify_bags, robot_trace, run_robots
from tests.robot_logs import Loggers, Logs, gaining, make_logs, stream_map, write_ros2

Case = tuple[Logs, dict, IdentifySettings]  # the logs, their stream map, the declared settings


def _clock(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    fast = gaining(logs, size / 100)
    return fast, stream_map(fast), CAMERA


def _mount(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    streams = stream_map(logs)
    x, y, z = streams["pose"]["mount"]["translation_m"]
    streams["pose"]["mount"] = {"translation_m": [x - size / 100, y, z]}
    return logs, streams, CAMERA


def _noisier(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """The camera `size` times as noisy as declared."""
    extra = math.sqrt(size**2 - 1.0)
    loggers = Loggers()
    positions = logs.positions + rng.normal(0.0, extra * loggers.position_std_m, logs.positions.shape)
    turned = Rotation.from_rotvec(rng.normal(0.0, extra * loggers.orientation_std_rad, (len(logs.orientations), 3)))
    orientations = (turned * Rotation.from_quat(logs.orientations)).as_quat()
    return replace(logs, positions=positions, orientations=orientations), stream_map(logs), CAMERA


def _stale(values: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """The rows, `fraction` of them replaced by the row before (a sensor that holds its last reading)."""
    held = values.copy()
    for i in np.sort(rng.choice(np.arange(1, len(values)), int(fraction * (len(values) - 1)), replace=False)):
        held[i] = held[i - 1]
    return held


def _stale_frames(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    stale = replace(
        logs,
        positions=_stale(logs.positions, size / 100, rng),
        orientations=_stale(logs.orientations, size / 100, np.random.default_rng(rng.integers(1 << 31))),
    )
    return stale, stream_map(stale), CAMERA


def _stale_joints(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    stale = replace(logs, joints=_stale(logs.joints, size / 100, rng))
    return stale, stream_map(stale), CAMERA


def _world_tilt(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    tilted = make_logs(trace, Loggers(camera_world_tilt_rad=math.radians(size)), rng)
    return tilted, stream_map(tilted), CAMERA


def _recorded(logs: Logs, rng: np.random.Generator) -> tuple[int, float]:
    """A family joint drawn at random: its column in the logs' joint states and its zero there."""
    joint = JOINT_NAMES[int(rng.integers(len(JOINT_NAMES)))]
    name = next(n for n, mapped in logs.joint_map.items() if mapped["joint"] == joint)
    return logs.names.index(name), logs.joint_map[name]["zero_rad"]


def _gain(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """One joint's encoder reading `size` percent more than the angle (about its zero)."""
    column, zero = _recorded(logs, rng)
    joints = logs.joints.copy()
    joints[:, column] = zero + (joints[:, column] - zero) * (1.0 + size / 100)
    return replace(logs, joints=joints), stream_map(logs), CAMERA


def _offset_joint(logs: Logs, size: float, rng: np.random.Generator) -> Logs:
    """One joint's encoder reading `size` degrees off."""
    column, _ = _recorded(logs, rng)
    joints = logs.joints.copy()
    joints[:, column] += math.radians(size)
    return replace(logs, joints=joints)


def _offset(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """One joint's encoder offset, with no offsets declared, read with the camera."""
    return _offset_joint(logs, size, rng), stream_map(logs), CAMERA


def _imu_offset(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """The same, read from the IMU alone: no camera to place the feet."""
    return _offset_joint(logs, size, rng), stream_map(logs, pose=False), IMU


def _clock_jump(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """The camera's clock stepping `size` ms ahead at a frame in the trial's middle half, as a
    time sync that corrects itself mid-recording does: no single offset or rate fits it."""
    frames = len(logs.pose_times)
    at = int(rng.integers(frames // 4, 3 * frames // 4))
    times = logs.pose_times.copy()
    times[at:] += size / 1000
    jumped = replace(logs, pose_times=times)
    return jumped, stream_map(jumped), CAMERA


def _imu_wander(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """The IMU's tilt wandering: a random walk about the body's x and y, `size` deg RMS at the end."""
    steps = rng.normal(0.0, 1.0, (len(logs.imu), 2)).cumsum(axis=0)
    walk = math.radians(size) * steps / max(np.sqrt(np.mean(steps[-1] ** 2)), 1e-9)
    turned = Rotation.from_rotvec(np.column_stack([walk, np.zeros(len(walk))]))
    imu = (Rotation.from_quat(logs.imu) * turned).as_quat()
    return replace(logs, imu=imu), stream_map(logs, pose=False), IMU


def _imu_tilted(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """The IMU mounted `size` deg off level against the body, about a horizontal axis drawn at random, and
    declared level (no tilt declared: its path then has no tilt to fit)."""
    heading = rng.uniform(0.0, 2 * math.pi)
    turned = Rotation.from_rotvec(math.radians(size) * np.array([math.cos(heading), math.sin(heading), 0.0]))
    imu = (Rotation.from_quat(logs.imu) * turned).as_quat()
    return replace(logs, imu=imu), stream_map(logs, pose=False), IMU


def _imu_late(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    late = replace(logs, imu_times=logs.imu_times + size / 1000)
    return late, stream_map(late, pose=False), IMU


def _remembering(times: np.ndarray, seconds: float, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) unit-variance errors at `times`, each keeping exp(-dt / seconds) of the one
    before: a filter that smooths its sensor over about `seconds`."""
    keep = np.exp(-np.diff(times, prepend=times[0]) / seconds)[:, None]
    draws = rng.normal(0.0, 1.0, (len(times), 3))
    errors = np.empty_like(draws)
    errors[0] = draws[0]
    for t in range(1, len(times)):
        errors[t] = keep[t] * errors[t - 1] + np.sqrt(1.0 - keep[t] ** 2) * draws[t]
    return errors


def _turned(orientations: np.ndarray, rotvecs: np.ndarray) -> np.ndarray:
    return (Rotation.from_rotvec(rotvecs) * Rotation.from_quat(orientations)).as_quat()


def _camera_remembering(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """The camera's noise, at its declared size a frame, smoothed over `size` s (a tracker's filter)."""
    loggers = Loggers()
    clean = make_logs(trace, replace(loggers, position_std_m=0.0, orientation_std_rad=0.0), rng)
    positions = clean.positions + loggers.position_std_m * _remembering(clean.pose_times, size, rng)
    turns = loggers.orientation_std_rad * _remembering(clean.pose_times, size, rng)
    smooth = replace(clean, positions=positions, orientations=_turned(clean.orientations, turns))
    return smooth, stream_map(smooth), CAMERA


def _imu_remembering(trace: PhysicsTrace, logs: Logs, size: float, rng: np.random.Generator) -> Case:
    """The IMU's noise, at its declared size a sample, smoothed over `size` s (its attitude filter)."""
    loggers = Loggers()
    clean = make_logs(trace, replace(loggers, orientation_std_rad=0.0), rng)
    turns = loggers.orientation_std_rad * _remembering(clean.imu_times, size, rng)
    smooth = replace(clean, imu=_turned(clean.imu, turns))
    return smooth, stream_map(smooth, pose=False), IMU


@dataclass(frozen=True)
class Departure:
    name: str
    unit: str
    sizes: tuple[float, ...]
    make: Callable[[PhysicsTrace, Logs, float, np.random.Generator], Case]


DEPARTURES = (
    Departure("camera clock gaining", "%", (0.25, 0.5, 1.0, 2.0), _clock),
    Departure("camera mount declared wrong", "cm", (0.5, 1.0, 2.0, 5.0), _mount),
    Departure("camera noisier than declared", "x", (1.5, 2.0, 3.0, 4.0), _noisier),
    Departure("camera frames stale", "%", (2.0, 5.0, 10.0, 25.0), _stale_frames),
    Departure("camera world tilted, no IMU", "deg", (0.5, 1.0, 2.0, 4.0), _world_tilt),
    Departure("one joint's encoder gain wrong", "%", (1.0, 3.0, 10.0, 30.0), _gain),
    Departure("one joint's encoder offset undeclared", "deg", (0.5, 1.0, 3.0, 10.0), _offset),
    Departure("joint states stale", "%", (2.0, 5.0, 10.0, 25.0), _stale_joints),
    Departure("imu tilt wandering", "deg", (0.25, 0.5, 1.0, 2.0), _imu_wander),
    Departure("imu late past the search", "ms", (100.0, 200.0, 300.0, 500.0), _imu_late),
    Departure("camera clock jumping mid-trial", "ms", (5.0, 10.0, 20.0, 50.0), _clock_jump),
    Departure("imu path, one joint's offset undeclared", "deg", (0.5, 1.0, 3.0, 10.0), _imu_offset),
    Departure("camera noise smoothed over time", "s", (0.1, 0.25, 0.5, 1.0), _camera_remembering),
    Departure("imu noise smoothed over time", "s", (0.1, 0.25, 0.5, 1.0), _imu_remembering),
    Departure("imu mounted tilted, undeclared", "deg", (0.25, 0.5, 1.0, 2.0), _imu_tilted),
)
FIRST_AUDIT = 10  # the first audit's departures, whose draws tests rebuild
SIZES = 4


def departure_stream(d: int, s: int) -> int:
    """The sensors-stream address of departure d at size s: the first audit's ten keep the
    addresses they had, later ones follow them, so adding a departure moves no draw."""
    if d < FIRST_AUDIT:
        return 1 + FIRST_AUDIT * s + d
    return 1 + FIRST_AUDIT * SIZES + SIZES * (d - FIRST_AUDIT) + s


def _sensors_rng(job: Job, trial: int, *address: int) -> np.random.Generator:
    """Trial 0's draws are the one-trial audit's; a later trial's its own."""
    return rng_for(job.seed, Purpose.SENSORS, job.index, *address, *((trial,) if trial else ()))


def chosen(names: str | None) -> tuple[Departure, ...]:
    """The departures whose names contain one of the comma-separated `names` (all: None)."""
    if not names:
        return DEPARTURES
    parts = [n.strip() for n in names.split(",") if n.strip()]
    picked = tuple(d for d in DEPARTURES if any(p in d.name for p in parts))
    if not picked:
        raise SystemExit(f"no departure matches {names!r}; they are: " + "; ".join(d.name for d in DEPARTURES))
    return picked


def run_robot(job: Job, departures: tuple[Departure, ...] = DEPARTURES) -> list[dict]:
    """Every departure at every size for one robot's recording of job.trials trials. Each
    trial's departure is drawn from the same stream (the same joint, the same draws), so a
    recording departs one way throughout; a departure's draws do not depend on which others run."""
    rows = []
    folder = Path(tempfile.mkdtemp(prefix="morphid-audit-"))
    try:
        with PhysicsSession() as session:
            traces = [robot_trace(session, job, t) for t in range(job.trials)]
            if any(trace is None for trace in traces):
                return []
            logs = [make_logs(trace, Loggers(), _sensors_rng(job, t, 0)) for t, trace in enumerate(traces)]
            for departure in departures:
                d = DEPARTURES.index(departure)
                for s, size in enumerate(departure.sizes):
                    bags = []
                    for t, (trace, trial_logs) in enumerate(zip(traces, logs)):
                        rng = rng_for(job.seed, Purpose.SENSORS, job.index, departure_stream(d, s))
                        changed, streams, settings = departure.make(trace, trial_logs, size, rng)
                        bags.append((write_ros2(changed, folder / f"{d}-{s}-{t}"), streams))
                    answer, _ = identify_bags(session, bags, settings)
                    for bag, _ in bags:
                        shutil.rmtree(bag, ignore_errors=True)
                    rows.append(
                        {
                            "departure": departure.name,
                            "size": size,
                            "trials": job.trials,
                            "robot": job.code,
                            "exact": str(answer.code) == job.code,
                            "certified": answer.certified,
                            "consistent": answer.consistency.consistent,
                            "stopped": str(answer.stopped),
                            "margin": answer.margin_nats,
                            "encoder_nats": answer.consistency.encoder_nats,
                            "freed_margin": None if answer.freed is None else answer.freed.nats,
                            "noise_scale": answer.consistency.noise_scale,
                            "residual_inflation": answer.consistency.residual_inflation,
                            "tilt_nats": answer.consistency.tilt_nats,
                            "mount_nats": answer.consistency.mount_nats,
                            "redeclared": answer.redeclared is not None,
                            "seconds": answer.seconds,
                        }
                    )
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return rows


def summary(rows: list[dict], departures: tuple[Departure, ...] = DEPARTURES) -> list[dict]:
    out = []
    for departure in departures:
        for size in departure.sizes:
            part = [r for r in rows if r["departure"] == departure.name and r["size"] == size]
            if not part:
                continue
            wrong_consistent = [r["margin"] for r in part if not r["exact"] and r["consistent"]]
            wrong_freed = [r["freed_margin"] for r in part if not r["exact"] and r["freed_margin"] is not None]
            out.append(
                {
                    "departure": departure.name,
                    "size": size,
                    "unit": departure.unit,
                    "robots": len(part),
                    "exact": float(np.mean([r["exact"] for r in part])),
                    "certified": float(np.mean([r["certified"] for r in part])),
                    "wrong_certified": sum(r["certified"] and not r["exact"] for r in part),
                    "best_wrong_consistent_margin": max(wrong_consistent, default=None),
                    "best_wrong_freed_margin": max(wrong_freed, default=None),
                    "seconds_p50": float(np.median([r["seconds"] for r in part])),
                }
            )
    return out


def plot(summaries: list[dict], path: Path, trials: int, departures: tuple[Departure, ...] = DEPARTURES) -> None:
    from matplotlib.figure import Figure

    columns = 4
    figure = Figure(figsize=(12, 2.6 * -(-len(departures) // columns) + 0.6))
    axes = np.atleast_1d(figure.subplots(-(-len(departures) // columns), columns)).ravel()
    for ax in axes[len(departures) :]:
        ax.set_visible(False)
    for ax, departure in zip(axes, departures):
        part = [s for s in summaries if s["departure"] == departure.name]
        x = range(len(part))
        ax.plot(x, [s["exact"] for s in part], "o-", label="exact")
        ax.plot(x, [s["certified"] for s in part], "s-", label="certified")
        ax.bar(x, [s["wrong_certified"] / s["robots"] for s in part], color="C3", alpha=0.6, label="certified, wrong")
        ax.set_xticks(list(x), [f"{s['size']:g}" for s in part])
        ax.set_xlabel(departure.unit, fontsize=8)
        ax.set_ylim(-0.02, 1.05)
        ax.set_title(departure.name, fontsize=8)
    axes[0].legend(fontsize=7)
    robots = max((s["robots"] for s in summaries), default=0)
    recording = "one trial" if trials == 1 else f"{trials} trials"
    figure.suptitle(
        f"identify on departures its model does not cover, {robots} robots a size, {recording}", fontsize=10
    )
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)


def _nats(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f} nats"


def main_audit(
    robots: int,
    seed: int,
    workers: int,
    json_path: Path | None,
    plot_path: Path | None,
    trials: int = 1,
    names: str | None = None,
) -> None:
    """bench/identify.py --audit [--departures NAMES]."""
    start = time.perf_counter()
    departures = chosen(names)

    def saved(rows: list[dict]) -> None:
        if json_path:
            document = {"seed": seed, "trials": trials, "summaries": summary(rows, departures), "rows": rows}
            json_path.write_text(json.dumps(document, indent=1))

    rows = run_robots(robots, seed, workers, functools.partial(run_robot, departures=departures), trials, saved)
    summaries = summary(rows, departures)
    print(
        f"{'departure':<40} {'size':>8} {'robots':>6} {'exact':>6} {'cert':>6} {'wrong+cert':>10} "
        f"{'best wrong consistent':>22} {'best wrong, freed':>17}"
    )
    for s in summaries:
        best = _nats(s["best_wrong_consistent_margin"])
        print(
            f"{s['departure']:<40} {s['size']:>5g} {s['unit']:<2} {s['robots']:>6} {s['exact']:>6.2f} "
            f"{s['certified']:>6.2f} {s['wrong_certified']:>10} {best:>22} {_nats(s['best_wrong_freed_margin']):>17}"
        )
    print(f"{time.perf_counter() - start:.0f} s")
    if plot_path:
        plot(summaries, plot_path, trials, departures)
