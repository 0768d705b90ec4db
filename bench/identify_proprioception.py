"""identify from roll, pitch and joints alone beside the camera case: bench/identify.py --no-position.

Robots are drawn with morphid's own sampling from the seed and babbled one trial each in
the simulator's world. Each is identified with its positions (camera-and-encoder noise,
the camera case) and, with the positions removed, at each proprioceptive level: white
IMU noise (0.5 or 1 deg) with 0.1 deg encoder noise, and an IMU tilted by a constant
N(0, 1 deg) per axis (declared, so it is fitted). Besides exact and certified it counts
the search's misses (the true code scores better than the answer: the search did not
reach it) against the score's (the answer scores better: the recording does not say).
A last class tilts the IMU N(0, 3 deg) per axis and does not say so: a departure the
model does not cover, where refusing is the right answer.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.world import ImuModel, SensorModel
from morphid.workers.babbling import babble_in_world
from morphid.workers.identify import Trial, identify
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import Frames, code_legs
from morphid.workers.identify.imu_mount_tilt import code_score, fit_tilt
from morphid.workers.identify.imu_white_noise import scorers
from morphid.workers.sampling import take_accepted
from morphid.workers.sim import PhysicsSession

CAMERA = NoiseModel.camera_and_encoders()
ENCODERS_RAD = math.radians(0.1)
# what certification would be at other evidence margins, from the same answers
CHECKED_MARGINS_NATS = (30.0, 45.0, 60.0)
UNCOVERED = "imu 0.5 deg, 3 deg tilt undeclared"  # identified as if the IMU were level: not in the model
LEVELS = {
    "camera (positions)": SensorModel(noise=CAMERA),
    "imu 0.5 deg": SensorModel(noise=NoiseModel(orientation_std_rad=math.radians(0.5), joint_std_rad=ENCODERS_RAD)),
    "imu 0.5 deg + 1 deg tilt": SensorModel(
        noise=NoiseModel(orientation_std_rad=math.radians(0.5), joint_std_rad=ENCODERS_RAD),
        imu=ImuModel(tilt_bias_std_rad=math.radians(1.0)),
    ),
    "imu 1 deg": SensorModel(noise=NoiseModel(orientation_std_rad=math.radians(1.0), joint_std_rad=ENCODERS_RAD)),
    UNCOVERED: SensorModel(
        noise=NoiseModel(orientation_std_rad=math.radians(0.5), joint_std_rad=ENCODERS_RAD),
        imu=ImuModel(tilt_bias_std_rad=math.radians(3.0)),
    ),
}


def _miss(trial: Trial, settings: IdentifySettings, answer: RobotCode, truth: RobotCode) -> str:
    """'search' when the true code scores better than the answer, else 'score': by the
    score the answer was searched with (with white IMU noise, each frame's tilt fitted;
    with a declared tilt, each code at a tilt fitted of its own)."""
    frames, noise = Frames.relative([trial]), HeightNoise.of(settings)
    if settings.imu.is_perfect and noise.jitter_rad > 0:
        _, fine = scorers(frames, noise)
        truth_score, answer_score = (fine.score(code_legs(code)) for code in (truth, answer))
    elif settings.imu.is_perfect:
        truth_score, answer_score = (code_score(frames, code, noise.relative_m) for code in (truth, answer))
    else:
        truth_score, answer_score = (
            fit_tilt(frames, code, noise.relative_m, settings.imu)[1] for code in (truth, answer)
        )
    return "search" if truth_score < answer_score else "score"


def run(robots: int, seed: int, json_path: Path | None, names: list[str]) -> list[dict]:
    """The named levels for every robot; the rows so far written to json_path after each robot."""
    rows = []
    with PhysicsSession() as session:
        accepted, _ = take_accepted(session, robots, seed)
        for index, (_, result) in enumerate(accepted):
            recording = babble_in_world(
                session, result.code, result.posture, BabblingSettings(trials=1), seed, (index, 0)
            )
            if recording.truth.dropped:
                continue
            truth = recording.truth.trials[0]
            for k, (name, sensors) in enumerate(LEVELS.items()):
                if name not in names:
                    continue
                seen = sensors.observe(
                    truth.base_position,
                    truth.base_orientation,
                    truth.joint_positions,
                    rng_for(seed, Purpose.SENSORS, index, k),
                )
                positions = sensors.imu.is_perfect and name.startswith("camera")
                trial = Trial(
                    truth.targets.astype(np.float64),
                    np.asarray(seen.base_position, np.float64) if positions else None,
                    np.asarray(seen.base_orientation, np.float64),
                    np.asarray(seen.joint_positions, np.float64),
                )
                settings = IdentifySettings.declaring(sensors, **({"imu": ImuModel()} if name == UNCOVERED else {}))
                answer = identify(session, [trial], settings)
                exact = str(answer.code) == str(result.code)
                rows.append(
                    {
                        "level": name,
                        "robot": str(result.code),
                        "exact": exact,
                        "certified": answer.certified,
                        "stopped": str(answer.stopped),
                        "margin": answer.margin_nats,
                        "support_rms": answer.consistency.support_rms,
                        "residual_inflation": answer.consistency.residual_inflation,
                        "below_fraction": answer.consistency.below_fraction,
                        "chi2": answer.consistency.imu_tilt_chi2,
                        "seconds": answer.seconds,
                        "miss": None if exact or positions else _miss(trial, settings, answer.code, result.code),
                    }
                )
            done = [r for r in rows if r["level"] != "camera (positions)"]
            wrong = sum(r["certified"] and not r["exact"] for r in done)
            print(f"  {index + 1}/{robots} robots, {wrong} certified and wrong without positions", flush=True)
            if json_path:
                json_path.write_text(json.dumps({"seed": seed, "rows": rows}))
    return rows


def summary(rows: list[dict], name: str) -> dict:
    part = [r for r in rows if r["level"] == name]
    exact = np.array([r["exact"] for r in part])
    certified = np.array([r["certified"] for r in part])
    return {
        "level": name,
        "robots": len(part),
        "exact": float(exact.mean()),
        "certified": float(certified.mean()),
        "wrong_certified": int((certified & ~exact).sum()),
        "search_misses": sum(r["miss"] == "search" for r in part),
        "score_misses": sum(r["miss"] == "score" for r in part),
        "certified_at_margin": {
            str(m): float(np.mean([r["stopped"] != "inconsistent" and r["margin"] >= m for r in part]))
            for m in CHECKED_MARGINS_NATS
        },
        "wrong_certified_at_margin": {
            str(m): sum(r["stopped"] != "inconsistent" and r["margin"] >= m and not r["exact"] for r in part)
            for m in CHECKED_MARGINS_NATS
        },
        "seconds_p50": float(np.median([r["seconds"] for r in part])),
        "margin_right_p05": float(np.quantile([r["margin"] for r in part if r["exact"]] or [np.nan], 0.05)),
        "margin_wrong_max": max([r["margin"] for r in part if not r["exact"]], default=None),
        "support_right_max": max([r["support_rms"] for r in part if r["exact"]], default=None),
        "inflation_right_max": max([r["residual_inflation"] for r in part if r["exact"]], default=None),
        "stopped": {s: sum(r["stopped"] == s for r in part) for s in sorted({r["stopped"] for r in part})},
    }


def main_no_position(robots: int, seed: int, json_path: Path | None, names: list[str] | None = None) -> None:
    """bench/identify.py --no-position: the table of docs/results.md (of the named rows;
    default all)."""
    unknown = set(names or ()) - set(LEVELS)
    if unknown:
        raise SystemExit(f"no such recording {sorted(unknown)}; the rows are {list(LEVELS)}")
    names = names or list(LEVELS)
    start = time.perf_counter()
    rows = run(robots, seed, json_path, names)
    print(
        f"{'recording':<26} {'robots':>6} {'exact':>6} {'cert':>6} {'wrong+cert':>10} {'search/score miss':>18} "
        f"{'p50 s':>6} {'margin right p05 / wrong max':>29}  stopped"
    )
    summaries = [summary(rows, name) for name in names]
    for s in summaries:
        wrong_max = "-" if s["margin_wrong_max"] is None else f"{s['margin_wrong_max']:.1f}"
        print(
            f"{s['level']:<26} {s['robots']:>6} {s['exact']:>6.2f} {s['certified']:>6.2f} {s['wrong_certified']:>10} "
            f"{s['search_misses']:>8}/{s['score_misses']:<9} {s['seconds_p50']:>6.2f} "
            f"{s['margin_right_p05']:>14.1f} / {wrong_max:<12}  {s['stopped']}"
        )
        at = ", ".join(
            f"{m}: {s['certified_at_margin'][m]:.2f} ({s['wrong_certified_at_margin'][m]} wrong)"
            for m in s["certified_at_margin"]
        )
        print(f"{'':<26} certified at margin {at}")
    print(f"{time.perf_counter() - start:.0f} s")
    if json_path:
        json_path.write_text(json.dumps({"seed": seed, "summaries": summaries, "rows": rows}, indent=1))
