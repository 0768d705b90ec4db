"""Serving identify: a request's recording as trials, and a classifier's prior.

The recording is checked here, before any work is handed to Ray, so a malformed body is
a 422 naming the field rather than a failed task.
"""

from __future__ import annotations

import numpy as np
from morphid.schemas.constants import NUM_JOINTS
from morphid.schemas.predict import RecordingIn
from morphid.schemas.rotations import EULER_DIM, POSITION_DIM, QUATERNION_DIM, quaternion_from_euler
from morphid.services.prediction import RecordingError, recording_array, recording_features
from morphid.trainer.metrics import robot_probabilities
from morphid.trainer.predict import Predictor
from morphid.workers.identify import Prior
from morphid.workers.replay import Trial


def _rows(name: str, value: list, rows: int, columns: int) -> np.ndarray:
    array = recording_array(name, value, 2).astype(np.float64)
    if array.shape != (rows, columns):
        raise RecordingError(f"{name} must have shape ({rows}, {columns}), got {array.shape}")
    return array


def recording_trials(recording: RecordingIn) -> list[Trial]:
    """The request's trials as arrays; Euler orientations become quaternions. A trial
    without base_position has none (an IMU and encoders): identify goes without it."""
    if recording.trials is None:
        raise RecordingError("identify needs raw trials (base pose and joints), not feature windows")
    trials = []
    for i, trial in enumerate(recording.trials):
        name = f"trials[{i}]"
        targets = recording_array(f"{name}.targets", trial.targets, 2).astype(np.float64)
        if targets.shape[0] < 1 or targets.shape[1] != NUM_JOINTS:
            raise RecordingError(f"{name}.targets must have shape (T >= 1, {NUM_JOINTS}), got {targets.shape}")
        rows = len(targets) + 1
        position = (
            None
            if trial.base_position is None
            else _rows(f"{name}.base_position", trial.base_position, rows, POSITION_DIM)
        )
        if trial.base_orientation is not None:
            orientation = _rows(f"{name}.base_orientation", trial.base_orientation, rows, QUATERNION_DIM)
            if np.any(np.linalg.norm(orientation, axis=1) == 0.0):
                raise RecordingError(f"{name}.base_orientation contains a zero-length quaternion")
        else:
            orientation = quaternion_from_euler(_rows(f"{name}.base_euler", trial.base_euler, rows, EULER_DIM))
        joints = _rows(f"{name}.joint_positions", trial.joint_positions, rows, NUM_JOINTS)
        trials.append(Trial(targets, position, orientation, joints))
    return trials


def model_prior(predictor: Predictor, recording: RecordingIn) -> Prior:
    """The classifier's per-head log-probabilities for this robot, trials combined."""
    return features_prior(predictor, recording_features(recording, predictor))


def features_prior(predictor: Predictor, features: np.ndarray) -> Prior:
    """The prior of one robot's (K, T, 33) model inputs."""
    leg, *joints = robot_probabilities(predictor.log_probs(features))
    tiny = np.finfo(np.float64).tiny
    return Prior(np.log(np.maximum(leg, tiny)), np.log(np.maximum(np.stack(joints), tiny)))
