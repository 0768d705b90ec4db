"""identify on recordings from worlds that are not the simulator: bench/identify.py --world.

Each class changes one thing a real robot changes (schemas.world), or all of them at once;
"tilted_camera" is one the declared model does not cover (the camera's frame turned 3 deg
about a random horizontal axis, so the ground is a slope in the recording): refused as
declared, and then either refused or certified on the recording levelled by the tilt its
test measured (redeclared); certified and wrong is the one wrong outcome. Robots are drawn with morphid's own sampling from the
seed, each babbled one trial per physics world (babble_in_world) and seen through the
class's sensors with camera-and-encoder noise on top.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from multiprocessing import Pool

import numpy as np
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.world import DynamicsRanges, FactorRange, SensorModel
from morphid.workers.babbling import babble_in_world
from morphid.workers.identify import Trial, identify
from morphid.workers.sampling import take_accepted
from morphid.workers.sim import PhysicsSession
from scipy.spatial.transform import Rotation

CAMERA = NoiseModel.camera_and_encoders()
MAX_DELAY_S = 0.125  # the latency class spans one sub-step either way
TILT_DEG = 3.0


@dataclass(frozen=True)
class WorldClass:
    name: str
    dynamics: DynamicsRanges = field(default_factory=DynamicsRanges)
    encoder_offset_std_rad: float = 0.0
    delayed: bool = False
    pose_drift_m: float = 0.0
    tilted: bool = False  # not in the world model
    noise_scale: float = 1.0  # of the camera noise, told to identify too: where the kinematic stage errs

    @property
    def noise(self) -> NoiseModel:
        return NoiseModel(
            position_std_m=self.noise_scale * CAMERA.position_std_m,
            orientation_std_rad=self.noise_scale * CAMERA.orientation_std_rad,
            joint_std_rad=self.noise_scale * CAMERA.joint_std_rad,
        )

    def sensors(self, rng: np.random.Generator) -> SensorModel:
        delay = float(rng.uniform(-MAX_DELAY_S, MAX_DELAY_S)) if self.delayed else 0.0
        return SensorModel(
            noise=self.noise,
            pose_delay_s=delay,
            encoder_offset_std_rad=self.encoder_offset_std_rad,
            pose_drift_m=self.pose_drift_m,
        )


FRICTION_LOW = DynamicsRanges(
    ground_friction=FactorRange(low=0.6, high=0.6), foot_friction=FactorRange(low=0.6, high=0.6)
)
MASSES = DynamicsRanges(mass_scale=FactorRange(low=0.85, high=1.15))
MOTORS = DynamicsRanges(motor_force=FactorRange(low=0.7, high=0.7), motor_speed=FactorRange(low=0.8, high=0.8))
CLASSES = {
    c.name: c
    for c in (
        WorldClass("simulator"),
        WorldClass("friction_x0.6", FRICTION_LOW),
        WorldClass(
            "friction_x1.5",
            DynamicsRanges(
                ground_friction=FactorRange(low=1.5, high=1.5), foot_friction=FactorRange(low=1.5, high=1.5)
            ),
        ),
        WorldClass("masses_0.85-1.15", MASSES),
        WorldClass("motors_70%_80%", MOTORS),
        WorldClass("encoder_offsets_1deg", encoder_offset_std_rad=math.radians(1.0)),
        WorldClass("latency_+-125ms", delayed=True),
        WorldClass("drift_1cm", pose_drift_m=0.01),
        WorldClass(
            "all_at_once",
            DynamicsRanges(
                ground_friction=FRICTION_LOW.ground_friction,
                foot_friction=FRICTION_LOW.foot_friction,
                mass_scale=MASSES.mass_scale,
                motor_force=MOTORS.motor_force,
                motor_speed=MOTORS.motor_speed,
            ),
            math.radians(1.0),
            True,
            0.01,
        ),
        WorldClass("noise_x2", noise_scale=2.0),
        WorldClass("noise_x4", noise_scale=4.0),
        WorldClass("tilted_camera_3deg", tilted=True),
    )
}
REAL_ROBOT = IdentifySettings(
    noise=CAMERA, encoder_offset_std_rad=math.radians(1.0), pose_drift_m=0.01
)  # what a user with a camera-tracked robot declares: the bench's settings in every class


def tilted(trial: Trial, rng: np.random.Generator) -> Trial:
    """The recording in a camera frame turned TILT_DEG about a random horizontal axis."""
    heading = rng.uniform(0, 2 * math.pi)
    turn = Rotation.from_rotvec(math.radians(TILT_DEG) * np.array([math.cos(heading), math.sin(heading), 0.0]))
    orientation = (turn * Rotation.from_quat(trial.base_orientation)).as_quat()
    return Trial(trial.targets, turn.apply(trial.base_position), orientation, trial.joint_positions)


@dataclass(frozen=True)
class Job:
    index: int
    code: str
    posture: object
    classes: tuple[str, ...]
    seed: int
    settings: IdentifySettings


def observe(session: PhysicsSession, job: Job, k: int) -> tuple[Trial, SensorModel, float] | None:
    """The robot's recording in class job.classes[k] (None when it kept falling there),
    the sensors it was seen through and the CPU seconds the babbling took."""
    world = CLASSES[job.classes[k]]
    rng = rng_for(job.seed, Purpose.WORLD, job.index, k)
    dynamics, sensors = world.dynamics.draw(rng), world.sensors(rng)
    start = time.process_time()
    recording = babble_in_world(
        session,
        RobotCode.parse(job.code),
        job.posture,
        BabblingSettings(trials=1),
        job.seed,
        (job.index, k),
        dynamics,
        sensors,
    )
    babble_s = time.process_time() - start
    if recording.truth.dropped:
        return None
    seen = recording.observed[0]
    trial = Trial(
        recording.truth.trials[0].targets.astype(np.float64),
        *(np.asarray(a, np.float64) for a in (seen.base_position, seen.base_orientation, seen.joint_positions)),
    )
    return (tilted(trial, rng) if world.tilted else trial), sensors, babble_s


def run_robot(job: Job) -> list[dict]:
    """Every class for one robot: babble in its world, observe, identify."""
    rows = []
    with PhysicsSession() as session:
        for k, name in enumerate(job.classes):
            seen = observe(session, job, k)
            if seen is None:
                rows.append({"class": name, "robot": job.code, "fell": True})
                continue
            trial, sensors, babble_s = seen
            result = identify(session, [trial], job.settings.model_copy(update={"noise": CLASSES[name].noise}))
            rows.append(
                {
                    "class": name,
                    "robot": job.code,
                    "fell": False,
                    "exact": str(result.code) == job.code,
                    "certified": result.certified,
                    "evidence": list(result.evidence),
                    "stopped": str(result.stopped),
                    "margin": result.margin_nats,
                    "support_rms": result.consistency.support_rms,
                    "residual_inflation": result.consistency.residual_inflation,
                    "below_fraction": result.consistency.below_fraction,
                    "offsets_chi2": result.consistency.offsets_chi2,
                    "tilt_nats": result.consistency.tilt_nats,
                    "delay_s": sensors.pose_delay_s,
                    "offset_s": result.time_offset_s,
                    "seconds": result.seconds,
                    "babble_s": babble_s,
                }
            )
    return rows


def jobs(robots: int, seed: int, classes: list[str], settings: IdentifySettings) -> list[Job]:
    with PhysicsSession() as session:
        accepted, _ = take_accepted(session, robots, seed)
    return [
        Job(i, str(result.code), result.posture, tuple(classes), seed, settings)
        for i, (_, result) in enumerate(accepted)
    ]


def run(robots: int, seed: int, classes: list[str], settings: IdentifySettings, workers: int) -> list[dict]:
    """Rows of every robot in every class, robots spread over `workers` processes."""
    out: list[dict] = []
    with Pool(workers) as pool:
        for done, rows in enumerate(pool.imap(run_robot, jobs(robots, seed, classes, settings)), 1):
            out += rows
            wrong = sum(r["certified"] and not r["exact"] for r in out if not r["fell"])
            print(f"  {done}/{robots} robots, {len(out)} answers, {wrong} certified and wrong", flush=True)
    return out


def summary(rows: list[dict], name: str) -> dict:
    part = [r for r in rows if r["class"] == name and not r["fell"]]
    exact = np.array([r["exact"] for r in part])
    certified = np.array([r["certified"] for r in part])
    delays = [abs(r["offset_s"] - r["delay_s"]) for r in part if r["delay_s"] != 0.0]
    return {
        "class": name,
        "robots": len(part),
        "fell": sum(r["fell"] for r in rows if r["class"] == name),
        "exact": float(exact.mean()),
        "certified": float(certified.mean()),
        "wrong_certified": int((certified & ~exact).sum()),
        "offset_error_ms_max": 1000 * max(delays) if delays else None,
        "offset_error_ms_p50": 1000 * float(np.median(delays)) if delays else None,
        "seconds_p50": float(np.median([r["seconds"] for r in part])),
        "margin_right_p05": float(np.quantile([r["margin"] for r in part if r["exact"]] or [np.nan], 0.05)),
        "margin_wrong_max": max([r["margin"] for r in part if not r["exact"]], default=None),
        "support_right_p95": float(np.quantile([r["support_rms"] for r in part if r["exact"]] or [np.nan], 0.95)),
        "support_right_max": max([r["support_rms"] for r in part if r["exact"]], default=None),
        "inflation_right_max": max([r["residual_inflation"] for r in part if r["exact"]], default=None),
        "tilt_right_max": max([r["tilt_nats"] for r in part if r["exact"]], default=None),
        "tilt_min": min([r["tilt_nats"] for r in part], default=None),
        "stopped": {s: sum(r["stopped"] == s for r in part) for s in sorted({r["stopped"] for r in part})},
    }


def main_worlds(names: str, robots: int, seed: int, workers: int, json_path) -> None:
    """bench/identify.py --world: the table of docs/results.md."""
    import json

    classes = list(CLASSES) if names == "all" else names.split(",")
    unknown = sorted(set(classes) - set(CLASSES))
    if unknown:
        raise SystemExit(f"unknown classes {unknown}; known: {', '.join(CLASSES)}")
    start = time.perf_counter()
    rows = run(robots, seed, classes, REAL_ROBOT, workers)
    print(
        f"{'class':<22} {'robots':>6} {'fell':>4} {'exact':>6} {'cert':>6} {'wrong+cert':>10} "
        f"{'offset err p50/max ms':>22} {'p50 s':>6}  stopped"
    )
    summaries = [summary(rows, name) for name in classes]
    for s in summaries:
        offset = (
            "-"
            if s["offset_error_ms_max"] is None
            else f"{s['offset_error_ms_p50']:.1f}/{s['offset_error_ms_max']:.1f}"
        )
        print(
            f"{s['class']:<22} {s['robots']:>6} {s['fell']:>4} {s['exact']:>6.2f} {s['certified']:>6.2f} "
            f"{s['wrong_certified']:>10} {offset:>22} {s['seconds_p50']:>6.2f}  {s['stopped']}"
        )
    answers = [r for r in rows if not r["fell"]]
    wrong = sum(r["certified"] and not r["exact"] for r in answers)
    print(f"{len(answers)} answers, {wrong} certified and wrong, {time.perf_counter() - start:.0f} s")
    if json_path:
        json_path.write_text(json.dumps({"seed": seed, "summaries": summaries, "rows": rows}, indent=1))
