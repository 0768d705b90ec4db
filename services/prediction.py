"""Serving trained models: a cache of loaded models and the predict / verify logic.

Several windows of one robot are combined as a product of experts: per head the summed
log-probabilities, renormalised. That is the combination the evaluation reports.
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Mapping

import numpy as np
from morphid.schemas.constants import NUM_FEATURES
from morphid.schemas.model_inputs import trial_inputs, trial_inputs_from_euler, widen_features
from morphid.schemas.morphology import HEAD_NAMES, LEG_PAIRS, InvalidCodeError, Labels, RobotCode
from morphid.schemas.predict import (
    TIMED_STREAMS,
    Alternative,
    Disagreement,
    HeadPrediction,
    PredictOptions,
    PredictRequest,
    PredictResponse,
    RecordingIn,
    TrialIn,
    VerifyRequest,
    VerifyResponse,
)
from morphid.schemas.rotations import quaternion_from_euler
from morphid.schemas.streams import OnClock, Stream, StreamError, on_substep_clock
from morphid.trainer.metrics import robot_probabilities
from morphid.trainer.predict import Predictor
from morphid.trainer.registry import ModelRegistry, RegisteredModel

CACHED_MODELS = 4
RECORDED_FIELDS = (*TIMED_STREAMS, "base_euler")  # a trial's arrays; base_euler is timed as base_orientation


class RecordingError(ValueError):
    """A recording that cannot be fed to the model; the message names the field."""


class ModelCache:
    """Loaded models stay in memory, least recently used first out."""

    def __init__(self, registry: ModelRegistry, size: int = CACHED_MODELS) -> None:
        self.registry, self.size = registry, size
        self._models: collections.OrderedDict[tuple[str, int], tuple[RegisteredModel, Predictor]] = (
            collections.OrderedDict()
        )
        self._lock = threading.Lock()

    def get(self, name: str, version: int | None = None) -> tuple[RegisteredModel, Predictor]:
        return self.cached(name, version) or self._load(name, version)

    def cached(self, name: str, version: int | None = None) -> tuple[RegisteredModel, Predictor] | None:
        """The model if it is loaded already, else None: resolving the version reads only
        model.json, so an event loop may ask, where loading weights would stall it."""
        registered = self.registry.get(name, version)  # ModelNotFoundError names what is missing
        key = (registered.name, registered.version)
        with self._lock:
            if key in self._models:
                self._models.move_to_end(key)
                return self._models[key]
        return None

    def _load(self, name: str, version: int | None) -> tuple[RegisteredModel, Predictor]:
        registered = self.registry.get(name, version)
        key = (registered.name, registered.version)
        loaded = (registered, Predictor.load(registered.path))
        with self._lock:
            self._models[key] = loaded
            while len(self._models) > self.size:
                self._models.popitem(last=False)
        return loaded


def recording_features(recording: RecordingIn, predictor: Predictor) -> np.ndarray:
    """(K, T, 33) float32 model inputs of one robot, T checked against the model's window.

    Feature windows (K, T, 30) carry no absolute pose: they serve the models that do not
    read it, and a model that does asks for raw trials.
    """
    if recording.features is not None:
        features = recording_array("features", recording.features, 3)
        if features.ndim != 3 or features.shape[2] != NUM_FEATURES:
            raise RecordingError(f"features must be (K, T, {NUM_FEATURES}), got {features.shape}")
        if predictor.reads_pose:
            raise RecordingError("this model reads the base's absolute pose: send raw trials, not feature windows")
        return _model_inputs(widen_features(features), predictor)
    windows = []
    for i, trial in enumerate(recording.trials):
        try:
            windows.append(_trial_inputs(trial_arrays(f"trials[{i}]", trial)[0]))
        except ValueError as e:
            raise RecordingError(f"trials[{i}]: {e}") from None
    if len({w.shape for w in windows}) > 1:
        raise RecordingError(f"trials have different lengths: {sorted({w.shape[0] for w in windows})} sub-steps")
    return _model_inputs(np.stack(windows), predictor)


def trials_features(trials: Mapping[str, np.ndarray], predictor: Predictor) -> np.ndarray:
    """(K, T, 33) model inputs of trials given as (K, rows, width) arrays by field name (an
    Arrow body's), checked as a JSON body's are."""
    try:
        return _model_inputs(_trial_inputs(trials), predictor)
    except ValueError as e:
        raise RecordingError(str(e)) from None


def trial_arrays(name: str, trial: TrialIn) -> tuple[dict[str, np.ndarray], OnClock | None]:
    """A JSON trial's streams as arrays by field name, one row per sub-step: as they are,
    or, for a timed trial, put onto the sub-step clock (schemas.streams), with what that
    made of them (each stream's report and its samples). RecordingError names a field
    that is not an array of numbers."""
    fields = {n: recording_array(f"{name}.{n}", v, 2) for n, v in trial if v is not None and n in RECORDED_FIELDS}
    if not trial.timed:
        return fields, None
    if "base_euler" in fields:
        fields["base_orientation"] = quaternion_from_euler(fields.pop("base_euler").astype(np.float64))
    streams = {
        n: Stream(_times(f"{name}.{n}_times_s", getattr(trial, f"{n}_times_s")), values) for n, values in fields.items()
    }
    try:
        resampled = on_substep_clock(streams, trial.start_s)
    except StreamError as e:
        raise RecordingError(f"{name}.{e}") from None
    return {n: a.astype(np.float32) for n, a in resampled.arrays.items()}, resampled


def _times(name: str, value: list[float]) -> np.ndarray:
    """A stream's times in float64: a clock's seconds since its epoch need all 53 bits."""
    times = np.asarray(value, dtype=np.float64)
    if not np.isfinite(times).all():
        raise RecordingError(f"{name} contains NaN or inf")
    return times


def _trial_inputs(arrays: Mapping[str, np.ndarray]) -> np.ndarray:
    """Model inputs of trials recorded with either orientation (a quaternion or Euler angles)."""
    if "targets" not in arrays:
        raise RecordingError("targets are missing: the classifier reads the commanded targets")
    if "base_position" not in arrays:
        raise RecordingError(
            "base_position is missing: the classifier reads the base's motion (identify takes a recording without it)"
        )
    if "base_orientation" in arrays:
        return trial_inputs(
            arrays["targets"], arrays["base_position"], arrays["base_orientation"], arrays["joint_positions"]
        )
    return trial_inputs_from_euler(
        arrays["targets"], arrays["base_position"], arrays["base_euler"], arrays["joint_positions"]
    )


def _model_inputs(features: np.ndarray, predictor: Predictor) -> np.ndarray:
    if not np.isfinite(features).all():
        raise RecordingError("features contain NaN or inf")
    if features.shape[1] != predictor.window:
        raise RecordingError(
            f"this model reads windows of {predictor.window} sub-steps, the recording has {features.shape[1]}"
        )
    return features


def recording_array(name: str, value: list, ndim: int) -> np.ndarray:
    """A request field as a float32 array of `ndim` dimensions, or RecordingError naming it."""
    try:
        array = np.asarray(value, dtype=np.float32)
    except (ValueError, TypeError):
        raise RecordingError(f"{name} is ragged: every row must have the same length") from None
    if array.ndim != ndim:
        raise RecordingError(f"{name} must be a {ndim}-d array of numbers, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise RecordingError(f"{name} contains NaN or inf")
    return array


def _head(name: str, p: np.ndarray, top_k: int) -> HeadPrediction:
    order = np.argsort(-p, kind="stable")[:top_k]
    best = int(order[0])
    return HeadPrediction(
        head=name,
        value=best,
        probability=float(p[best]),
        top_k=[Alternative(value=int(c), probability=float(p[c])) for c in order],
    )


def predict(model: RegisteredModel, predictor: Predictor, request: PredictRequest) -> PredictResponse:
    features = recording_features(request, predictor)
    return predict_response(model, predictor, features, predictor.log_probs(features), request)


def predict_response(
    model: RegisteredModel,
    predictor: Predictor,
    features: np.ndarray,
    log_probs: list[np.ndarray],
    options: PredictOptions,
) -> PredictResponse:
    """The answer from the windows' per-head log-probabilities, which the server computes
    for several requests in one forward pass."""
    probabilities = robot_probabilities(log_probs)
    heads = [_head(name, p, options.top_k) for name, p in zip(HEAD_NAMES, probabilities)]
    labels = Labels(heads[0].value, tuple(h.value for h in heads[1:]))  # type: ignore[arg-type]
    code = RobotCode.from_labels(labels)
    urdf = latent = None
    if options.include_urdf:
        from morphid.workers.urdf import urdf_xml

        urdf = urdf_xml(code)
    if options.include_latent:
        latent = predictor.latent(features).mean(axis=0).tolist()
    return PredictResponse(
        model=model.name,
        version=model.version,
        code=str(code),
        leg_faces=LEG_PAIRS[labels.leg],
        leg=heads[0],
        joints=heads[1:],
        confidence=float(np.prod([h.probability for h in heads])),
        windows=len(features),
        urdf=urdf,
        latent=latent,
    )


def verify(model: RegisteredModel, predictor: Predictor, request: VerifyRequest) -> VerifyResponse:
    features = recording_features(request, predictor)
    return verify_response(model, predictor, features, predictor.log_probs(features), request)


def verify_response(
    model: RegisteredModel,
    predictor: Predictor,
    features: np.ndarray,
    log_probs: list[np.ndarray],
    request: VerifyRequest,
) -> VerifyResponse:
    """How likely the recording still comes from `expected_code`, and which heads disagree
    (the paper's motivation: noticing a changed or damaged body)."""
    try:
        expected = RobotCode.parse(request.expected_code)
    except InvalidCodeError as e:
        raise RecordingError(f"expected_code: {e}") from None
    probabilities = robot_probabilities(log_probs)
    want = (expected.labels.leg, *expected.labels.joints)
    got = tuple(int(p.argmax()) for p in probabilities)
    disagreements = [
        Disagreement(head=name, expected=w, predicted=g, probability_of_expected=float(p[w]))
        for name, w, g, p in zip(HEAD_NAMES, want, got, probabilities)
        if w != g
    ]
    predicted = RobotCode.from_labels(Labels(got[0], got[1:]))  # type: ignore[arg-type]
    return VerifyResponse(
        model=model.name,
        version=model.version,
        expected_code=str(expected),
        predicted_code=str(predicted),
        same=not disagreements,
        probability_same=float(np.prod([p[w] for p, w in zip(probabilities, want)])),
        disagreements=disagreements,
        windows=len(features),
    )
