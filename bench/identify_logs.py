"""identify on a robot's own logs, written as bags and read back: bench/identify.py --logs.

Each robot is drawn with morphid's sampling, babbled one trial in a world of its own
(friction 0.6-1.5, masses 0.85-1.15, motors 70-100%) and recorded at every physics step
(workers.physics_rate). Its loggers then sample it as a real robot's do (tests.robot_logs:
joint states at 100 Hz under its own names and signs, the pose at 200 Hz with 1 ms jitter,
30 ms late, 3 frames dropped, from a camera 5 cm off the body centre whose origin is where
it started, an IMU at 200 Hz), the logs are written as a ROS 2 MCAP bag, and identify reads
them back through a stream map, as `morphid identify BAG --streams map.yaml` does:

- camera: the declared camera and encoder noise, the ground unknown, the offset estimated;
- camera, clock 0.5% fast: the pose's stamps gain 5 ms a second (the rate estimated);
- camera, clock 2% fast: past max_clock_rate (1%): every answer must be refused;
- camera, mount declared 5 cm wrong: the lever arm declared 0: every answer must be refused;
- camera, world tilted 4 deg, gravity from the IMU: the camera's world turned against
  gravity, levelled by the IMU's (`gravity: imu`);
- imu: the pose left out of the map, the IMU's white noise and the encoders' declared;
- imu, 40 ms late: the IMU's stamps 40 ms after its samples (the offset estimated).

Prints per class exact, certified, certified and wrong, the error of the time offset (where
it is known: 30 ms for the camera, 40 ms for the late IMU) and of the clock rate, the
fitted camera mount's error, and CPU seconds of reading and of identify; and what reading
and resampling a 60 s bag costs.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from multiprocessing import Pool
from pathlib import Path

import numpy as np
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.schemas.predict import RecordingIn
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.stream_map import StreamMap
from morphid.schemas.world import DynamicsRanges, FactorRange
from morphid.services.identification import recording_trials
from morphid.services.robot_logs import timed_trial
from morphid.workers.identify import identify
from morphid.workers.identify.answer import Identification
from morphid.workers.physics_rate import PhysicsTrace, babble_at_physics_rate
from morphid.workers.sampling import take_accepted
from morphid.workers.sim import PhysicsSession

from tests.robot_logs import Loggers, gaining, make_logs, stream_map, write_ros2

WORLD = DynamicsRanges(
    ground_friction=FactorRange(low=0.6, high=1.5),
    foot_friction=FactorRange(low=0.6, high=1.5),
    mass_scale=FactorRange(low=0.85, high=1.15),
    motor_force=FactorRange(low=0.7, high=1.0),
    motor_speed=FactorRange(low=0.8, high=1.0),
)
CAMERA = IdentifySettings(noise=NoiseModel.camera_and_encoders(), ground_height_m=None)
IMU = IdentifySettings(noise=NoiseModel(orientation_std_rad=math.radians(0.5), joint_std_rad=math.radians(0.1)))
FAST_RATE, TOO_FAST_RATE = 0.005, 0.02  # how much later the pose runs every second
IMU_DELAY_S = 0.04
WORLD_TILT_RAD = math.radians(4.0)
CLASSES = (
    "camera",
    "camera, clock 0.5% fast",
    "camera, clock 2% fast",
    "camera, mount declared 5 cm wrong",
    "camera, world tilted 4 deg, gravity from the IMU",
    "imu",
    "imu, 40 ms late",
)
TRUE_OFFSET_S = {"camera": Loggers().pose_delay_s, "imu, 40 ms late": IMU_DELAY_S, "imu": 0.0}
TRUE_RATE = {"camera": 0.0, "camera, clock 0.5% fast": FAST_RATE}


@dataclass(frozen=True)
class Job:
    index: int
    code: str
    posture: object
    seed: int
    trials: int = 1  # the trials a recording holds (bench/identify.py --audit --trials)


def identify_bag(
    session: PhysicsSession, bag: Path, streams: dict, settings: IdentifySettings
) -> tuple[Identification, float]:
    """identify on a bag read through its stream map, as `morphid identify BAG --streams` reads it; and the CPU
    seconds of reading it."""
    return identify_bags(session, [(bag, streams)], settings)


def identify_bags(
    session: PhysicsSession, bags: list[tuple[Path, dict]], settings: IdentifySettings
) -> tuple[Identification, float]:
    """identify on one recording of several trials, each a bag read through its own stream map."""
    start = time.process_time()
    body = {"trials": [timed_trial(bag, StreamMap.model_validate(streams)) for bag, streams in bags]}
    trials, _ = recording_trials(RecordingIn.model_validate(body))
    read_s = time.process_time() - start
    return identify(session, trials, settings), read_s


def robot_trace(session: PhysicsSession, job: Job, trial: int = 0) -> PhysicsTrace | None:
    """One of the robot's trials in a world of its own, at every physics step; None where it fell."""
    dynamics = WORLD.draw(rng_for(job.seed, Purpose.WORLD, job.index, 0))
    code = RobotCode.parse(job.code)
    return babble_at_physics_rate(
        session, code, job.posture, BabblingSettings(trials=1), job.seed, (job.index, trial), dynamics
    )


def run_robots(
    robots: int,
    seed: int,
    workers: int,
    run: Callable[[Job], list[dict]],
    trials: int = 1,
    saved: Callable[[list[dict]], None] | None = None,
) -> list[dict]:
    """`run`'s rows for `robots` robots drawn with morphid's sampling, `workers` at a time,
    progress printed as they come, and handed to `saved` after each robot so that a run of
    hours stopped part way still leaves the robots it finished."""
    with PhysicsSession() as session:
        accepted, _ = take_accepted(session, robots, seed)
    jobs = [Job(i, str(result.code), result.posture, seed, trials) for i, (_, result) in enumerate(accepted)]
    rows: list[dict] = []
    with Pool(workers) as pool:
        for done, part in enumerate(pool.imap(run, jobs), 1):
            rows += part
            wrong = sum(r["certified"] and not r["exact"] for r in rows if not r.get("fell"))
            print(f"  {done}/{robots} robots, {wrong} certified and wrong", flush=True)
            if saved:
                saved(rows)
    return rows


def run_robot(job: Job) -> list[dict]:
    """Every class for one robot: its trace, its logs as bags, identify on them."""
    rows = []
    folder = Path(tempfile.mkdtemp(prefix="morphid-logs-"))
    try:
        with PhysicsSession() as session:
            trace = robot_trace(session, job)
            if trace is None:
                return [{"class": name, "robot": job.code, "fell": True} for name in CLASSES]
            rng = rng_for(job.seed, Purpose.SENSORS, job.index, 0)
            logs = make_logs(trace, Loggers(), rng)
            tilted = make_logs(trace, Loggers(camera_world_tilt_rad=WORLD_TILT_RAD), rng)
            bags = {
                "bag": logs,
                "fast": gaining(logs, FAST_RATE),
                "too fast": gaining(logs, TOO_FAST_RATE),
                "tilted": tilted,
                "late imu": replace(logs, imu_times=logs.imu_times + IMU_DELAY_S),
            }
            for name, written in bags.items():
                write_ros2(written, folder / name)
            wrong = stream_map(logs)
            wrong["pose"]["mount"] = {"translation_m": [0.0, 0.0, 0.0]}
            cases = {
                "camera": ("bag", stream_map(logs), CAMERA),
                "camera, clock 0.5% fast": ("fast", stream_map(bags["fast"]), CAMERA),
                "camera, clock 2% fast": ("too fast", stream_map(bags["too fast"]), CAMERA),
                "camera, mount declared 5 cm wrong": ("bag", wrong, CAMERA),
                "camera, world tilted 4 deg, gravity from the IMU": (
                    "tilted",
                    stream_map(tilted, gravity="imu"),
                    CAMERA,
                ),
                "imu": ("bag", stream_map(logs, pose=False), IMU),
                "imu, 40 ms late": ("late imu", stream_map(bags["late imu"], pose=False), IMU),
            }
            for name, (bag, streams, settings) in cases.items():
                answer, read_s = identify_bag(session, folder / bag, streams, settings)
                rows.append(
                    {
                        "class": name,
                        "robot": job.code,
                        "fell": False,
                        "exact": str(answer.code) == job.code,
                        "certified": answer.certified,
                        "stopped": str(answer.stopped),
                        "margin": answer.margin_nats,
                        "support_rms": answer.consistency.support_rms,
                        "residual_inflation": answer.consistency.residual_inflation,
                        "encoder_nats": answer.consistency.encoder_nats,
                        "freed_margin": None if answer.freed is None else answer.freed.nats,
                        "offset_s": answer.time_offset_s,
                        "clock_rate": answer.clock_rate,
                        "mount_error_m": answer.consistency.mount_error_m,
                        "read_s": read_s,
                        "seconds": answer.seconds,
                    }
                )
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return rows


def reading_cost(seconds: float = 60.0) -> dict:
    """CPU of reading a `seconds`-long bag (joint states and commands at 100 Hz, the pose and
    the IMU at 200 Hz) and putting it onto the sub-step clock; the content is a smooth motion."""

    t = np.arange(0.0, seconds + 1e-9, 1 / 240)
    angles = 0.3 * np.sin(np.outer(t, np.linspace(0.5, 1.5, 12)))
    trace = PhysicsTrace(
        t,
        np.column_stack([0.01 * np.sin(t), 0.01 * np.cos(t), 0.2 + 0.001 * np.sin(3 * t)]),
        np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1)),
        angles,
        np.zeros((int(seconds / 0.125), 12)),
        0.125 * np.arange(int(seconds / 0.125)),
        (),
    )
    folder = Path(tempfile.mkdtemp(prefix="morphid-read-"))
    try:
        logs = make_logs(trace, Loggers(), np.random.default_rng(0))
        write_ros2(logs, folder / "bag")
        streams = StreamMap.model_validate(stream_map(logs))
        start = time.process_time()
        body = {"trials": [timed_trial(folder / "bag", streams)]}
        read_s = time.process_time() - start
        recording_trials(RecordingIn.model_validate(body))
        return {"bag_s": seconds, "read_s": read_s, "read_and_resample_s": time.process_time() - start}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def summary(rows: list[dict], name: str) -> dict:
    part = [r for r in rows if r["class"] == name and not r["fell"]]
    exact = np.array([r["exact"] for r in part])
    certified = np.array([r["certified"] for r in part])
    offsets = [abs(r["offset_s"] - TRUE_OFFSET_S[name]) for r in part] if name in TRUE_OFFSET_S else []
    rates = [abs(r["clock_rate"] - TRUE_RATE[name]) for r in part] if name in TRUE_RATE else []
    mounts = [np.hypot(*(np.array(r["mount_error_m"]) - [0.05, 0.0])) for r in part if "mount" in name]
    return {
        "class": name,
        "robots": len(part),
        "exact": float(exact.mean()),
        "certified": float(certified.mean()),
        "wrong_certified": int((certified & ~exact).sum()),
        "offset_error_ms_p50": 1000 * float(np.median(offsets)) if offsets else None,
        "offset_error_ms_p95": 1000 * float(np.quantile(offsets, 0.95)) if offsets else None,
        "rate_error_pct_p50": 100 * float(np.median(rates)) if rates else None,
        "rate_error_pct_p95": 100 * float(np.quantile(rates, 0.95)) if rates else None,
        "mount_error_cm_p95": 100 * float(np.quantile(mounts, 0.95)) if mounts else None,
        "read_s_p50": float(np.median([r["read_s"] for r in part])),
        "seconds_p50": float(np.median([r["seconds"] for r in part])),
        "margin_wrong_max": max([r["margin"] for r in part if not r["exact"]], default=None),
        "stopped": {s: sum(r["stopped"] == s for r in part) for s in sorted({r["stopped"] for r in part})},
    }


def _figure(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _pair(summary: dict, name: str, digits: int) -> str:
    """A figure's p50/p95, or '-' where the class has none."""
    if summary[f"{name}_p50"] is None:
        return "-"
    return f"{summary[f'{name}_p50']:.{digits}f}/{summary[f'{name}_p95']:.{digits}f}"


def main_logs(robots: int, seed: int, workers: int, json_path: Path | None) -> None:
    """bench/identify.py --logs: the table of docs/results.md."""
    start = time.perf_counter()
    rows = run_robots(robots, seed, workers, run_robot)
    summaries = [summary(rows, name) for name in CLASSES]
    print(
        f"{'class':<48} {'robots':>6} {'exact':>6} {'cert':>6} {'wrong+cert':>10} {'offset err ms':>14} "
        f"{'rate err %':>11} {'mount cm':>8} {'read s':>7} {'p50 s':>6}  stopped"
    )
    for s in summaries:
        print(
            f"{s['class']:<48} {s['robots']:>6} {s['exact']:>6.2f} {s['certified']:>6.2f} {s['wrong_certified']:>10} "
            f"{_pair(s, 'offset_error_ms', 1):>14} {_pair(s, 'rate_error_pct', 3):>11} "
            f"{_figure(s['mount_error_cm_p95'], 1):>8} {s['read_s_p50']:>7.2f} {s['seconds_p50']:>6.2f}  {s['stopped']}"
        )
    cost = reading_cost()
    print(
        f"a {cost['bag_s']:.0f} s bag: read {cost['read_s']:.2f} s, read and resampled {cost['read_and_resample_s']:.2f} s of CPU"
    )
    print(f"{time.perf_counter() - start:.0f} s")
    if json_path:
        json_path.write_text(
            json.dumps({"seed": seed, "summaries": summaries, "reading": cost, "rows": rows}, indent=1)
        )
