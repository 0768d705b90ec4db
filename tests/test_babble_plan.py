"""The babble plan a robot plays: exported per joint name with times, it is babbling's own trial."""

from __future__ import annotations

import csv
import json

import numpy as np
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import SUBSTEPS_PER_STEP, TARGET_SCALE_RAD
from morphid.schemas.model_inputs import JOINT_NAMES
from morphid.schemas.streams import Stream, on_substep_clock
from morphid.schemas.world import SUBSTEP_S
from morphid.services.cli import main
from morphid.workers.babbling import babble_robot
from morphid.workers.gait import walk_cycle
from morphid.workers.sampling import take_accepted

SEED = 4
STEPS = 3


def _plan(path) -> tuple[np.ndarray, np.ndarray]:
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    times = np.array([float(r["time_s"]) for r in rows])
    return times, np.array([[float(r[name]) for name in JOINT_NAMES] for r in rows])


def test_the_plan_played_at_100_hz_is_the_trial_babbling_records(session, tmp_path, capsys):
    """Exported at a servo's 100 Hz (which switches a few ms after each sub-step starts),
    read back onto the sub-step clock, the plan's commands are the recorded trial's bit
    for bit, and played in the simulator from the rest posture they reproduce its motion."""
    (_, robot), *_ = take_accepted(session, 1, SEED)[0]
    posture = ",".join(repr(a) for a in robot.posture.angles)
    args = ["babble", "--posture", posture, "--seed", str(SEED), "--steps", str(STEPS), "-o", str(tmp_path / "p.csv")]
    assert main(args) == 0
    capsys.readouterr()
    times, angles = _plan(tmp_path / "p.csv")
    assert np.allclose(np.diff(times), 0.01) and times[0] == 0.0
    resampled = on_substep_clock({"targets": Stream(times, angles / TARGET_SCALE_RAD)})
    settings = BabblingSettings(trials=1, steps=STEPS)
    trial = babble_robot(
        session.load(robot.code), robot.posture, settings, SEED, (0, 0), code=robot.code, robot_index=0
    ).trials[0]
    played = resampled.arrays["targets"].astype(np.float32)
    assert np.array_equal(played, trial.targets[: len(played)])
    described = json.loads((tmp_path / "p.json").read_text())
    schedule = np.asarray(described["trials"][0]["schedule_targets_normalised"], np.float32)
    assert np.array_equal(schedule, trial.targets) and described["rest_posture_rad"] == list(robot.posture.angles)
    assert np.allclose(np.asarray(described["trials"][0]["gait_parameters"], np.float32), trial.gait_parameters)

    simulated = session.load(robot.code)
    simulated.reset(np.asarray(robot.posture.angles), robot.posture.base_position, robot.posture.base_orientation)
    joints = [simulated.joint_positions()]
    for first in range(0, len(schedule), SUBSTEPS_PER_STEP):
        walk_cycle(
            simulated, schedule[first : first + SUBSTEPS_PER_STEP], lambda _: joints.append(simulated.joint_positions())
        )
    assert np.array_equal(np.asarray(joints, np.float32), trial.joint_positions)
    assert described["substep_s"] == SUBSTEP_S


def test_a_known_code_babbles_from_the_posture_robot_check_gives(tmp_path, capsys):
    code = "10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"
    assert main(["robot", "check", code]) == 0
    checked = json.loads(capsys.readouterr().out)["rest_posture_rad"]
    assert main(["babble", code, "--steps", "1", "-o", str(tmp_path / "p.csv")]) == 0
    planned = json.loads((tmp_path / "p.json").read_text())["rest_posture_rad"]
    assert np.allclose(planned, [checked[name] for name in JOINT_NAMES], atol=1e-6)


def test_a_posture_that_is_not_12_angles_within_the_limits_is_refused(tmp_path, capsys):
    out = tmp_path / "p.csv"
    assert main(["babble", "--posture", "0.1,0.2", "-o", str(out)]) == 2
    assert "12 finite angles" in capsys.readouterr().err and not out.exists()
    assert main(["babble", "--posture", ",".join(["2.0"] * 12), "-o", str(out)]) == 2
    assert "60 deg" in capsys.readouterr().err
    assert main(["babble", "-o", str(out)]) == 2
    assert "give a CODE" in capsys.readouterr().err
