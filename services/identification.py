"""Serving identify: a request's recording as trials, and a classifier's prior.

The recording is checked here, before any work is handed to Ray, so a malformed body is
a 422 naming the field rather than a failed task.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np
from morphid.schemas.constants import NUM_JOINTS
from morphid.schemas.predict import RecordingIn
from morphid.schemas.rotations import EULER_DIM, POSITION_DIM, QUATERNION_DIM, quaternion_from_euler
from morphid.schemas.streams import StreamReport
from morphid.services.prediction import RecordingError, recording_features, trial_arrays, trials_features
from morphid.trainer.metrics import robot_probabilities
from morphid.trainer.predict import Predictor
from morphid.workers.identify import Prior, Trial


def _rows(name: str, array: np.ndarray, rows: int, columns: int) -> np.ndarray:
    if array.shape != (rows, columns):
        raise RecordingError(f"{name} must have shape ({rows}, {columns}), got {array.shape}")
    if not np.isfinite(array).all():
        raise RecordingError(f"{name} contains NaN or inf")
    return array.astype(np.float64)


def _trial(name: str, fields: Mapping[str, np.ndarray]) -> Trial:
    """One trial of 2-d arrays by field name, checked; Euler orientations become quaternions.
    Without base_position it has none (an IMU and encoders): identify goes without it.
    Without targets (a timed recording of a robot that logged no commands) they are NaN:
    the geometry reads none, a replay refuses them."""
    turn = "base_euler" if "base_euler" in fields else "base_orientation"  # the orientation, either way
    missing = [n for n in (turn, "joint_positions") if n not in fields]
    if missing:
        raise RecordingError(f"{name} lacks {', '.join(missing)}")
    joints = fields["joint_positions"]
    if "targets" in fields:
        targets = fields["targets"]
        if targets.ndim != 2 or targets.shape[0] < 1 or targets.shape[1] != NUM_JOINTS:
            raise RecordingError(f"{name}.targets must have shape (T >= 1, {NUM_JOINTS}), got {targets.shape}")
        targets = _rows(f"{name}.targets", targets, *targets.shape)
    elif joints.ndim == 2 and len(joints) >= 2:
        targets = np.full((len(joints) - 1, NUM_JOINTS), np.nan)
    else:
        raise RecordingError(f"{name}.joint_positions must have shape (T + 1 >= 2, {NUM_JOINTS}), got {joints.shape}")
    rows = len(targets) + 1
    position = fields.get("base_position")
    if position is not None:
        position = _rows(f"{name}.base_position", position, rows, POSITION_DIM)
    if turn == "base_orientation":
        orientation = _rows(f"{name}.base_orientation", fields[turn], rows, QUATERNION_DIM)
        if np.any(np.linalg.norm(orientation, axis=1) == 0.0):
            raise RecordingError(f"{name}.base_orientation contains a zero-length quaternion")
    else:
        orientation = quaternion_from_euler(_rows(f"{name}.base_euler", fields[turn], rows, EULER_DIM))
    return Trial(targets, position, orientation, _rows(f"{name}.joint_positions", joints, rows, NUM_JOINTS))


def recording_trials(recording: RecordingIn) -> tuple[list[Trial], list[list[StreamReport]] | None]:
    """A JSON body's trials as arrays on the sub-step clock, checked, and for a timed
    recording each trial's stream reports (None for one without times)."""
    if recording.trials is None:
        raise RecordingError("identify needs raw trials (base pose and joints), not feature windows")
    trials, reports = [], []
    for i, trial in enumerate(recording.trials):
        arrays, resampled = trial_arrays(f"trials[{i}]", trial)
        built = _trial(f"trials[{i}]", arrays)
        if resampled is not None:  # the pairing of the clocks reads the joints as logged
            built = replace(built, joint_stream=resampled.sources["joint_positions"])
        trials.append(built)
        reports.append(None if resampled is None else resampled.reports)
    return trials, None if all(r is None for r in reports) else [r or [] for r in reports]


def arrays_trials(arrays: Mapping[str, np.ndarray]) -> list[Trial]:
    """An Arrow or Parquet body's trials, (K, rows, width) arrays by field name, as a JSON
    body's are checked: straight from the arrays, no lists in between."""
    count = len(next(iter(arrays.values())))
    return [_trial(f"trials[{k}]", {name: array[k] for name, array in arrays.items()}) for k in range(count)]


def model_prior(predictor: Predictor, recording: RecordingIn) -> Prior:
    """The classifier's per-head log-probabilities for this robot, trials combined."""
    return features_prior(predictor, recording_features(recording, predictor))


def arrays_prior(predictor: Predictor, arrays: Mapping[str, np.ndarray]) -> Prior:
    """model_prior of trials given as (K, rows, width) arrays by field name."""
    return features_prior(predictor, trials_features(arrays, predictor))


def features_prior(predictor: Predictor, features: np.ndarray) -> Prior:
    """The prior of one robot's (K, T, 33) model inputs."""
    leg, *joints = robot_probabilities(predictor.log_probs(features))
    tiny = np.finfo(np.float64).tiny
    return Prior(np.log(np.maximum(leg, tiny)), np.log(np.maximum(np.stack(joints), tiny)))
