"""identify: a robot's exact configuration from its recording, with no trained model.

Two stages, each doing what it is good at. The kinematic stage (contact_scoring) ranks
all 10,368 candidates of each right leg by how their geometry meets the ground over every
frame, which finds the true leg first almost always but cannot prove it. The replay stage
(replay) checks it: it simulates the best-ranked code and the next ones, and certifies the
answer when its replay matches the recording within what the noise explains and theirs
do not. Replay alone cannot search (the error landscape is rugged); kinematics alone
cannot certify. An optional prior (a classifier's per-head log-probabilities) reorders
the combinations before they are replayed.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import NUM_JOINT_CODES, RIGHT_FACES
from morphid.schemas.identify import IdentifyResponse, IdentifySettings, LegCandidateOut
from morphid.schemas.morphology import LEG_PAIRS, LegCode, RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.workers.contact_scoring import LegScores, base_z_rows, height_noise_m, right_leg_heights, score_heights
from morphid.workers.replay import Trial, certify_threshold, replay_error
from morphid.workers.sim import PhysicsSession

REPORTED_PER_LEG = 5
COMBINED_PER_LEG = 24  # each leg's best candidates that are paired into codes
CERTIFY_MARGIN = 1.5  # the next codes' replay error over the answer's, at least ...
CERTIFY_GAP = (
    1.0  # ... and this much more, in noise units: under heavy noise every code replays at ~1 (bench/identify.py)
)
MAX_CERTIFIED_HEIGHT_NOISE_M = (
    0.008  # certificates were measured sound up to 2x camera noise (7 mm); at 4x (13.5 mm) they were not
)
_CODE_SHAPE = (len(RIGHT_FACES), NUM_JOINT_CODES, NUM_JOINT_CODES, NUM_JOINT_CODES)


@dataclass(frozen=True)
class Prior:
    """Log-probabilities of a classifier's heads: leg pattern (30) and six joints (6, 12)."""

    leg: np.ndarray  # (30,)
    joints: np.ndarray  # (6, 12)


@dataclass(frozen=True)
class LegCandidate:
    leg: LegCode
    score: float  # negative log-likelihood of the kinematic stage, lower is better
    ground_m: float  # the ground height it was scored at


@dataclass(frozen=True)
class Identification:
    code: RobotCode
    certified: bool
    replay_error: float  # normalised; certified when <= threshold
    threshold: float
    replays: int
    stopped: str  # "certified", "over_threshold" (the answer's replay), "not_unique" (a runner-up's), "noise_too_high"
    legs: tuple[list[LegCandidate], list[LegCandidate]]  # the best REPORTED_PER_LEG of legs 1 and 2
    kinematic_s: float
    replay_s: float

    @property
    def seconds(self) -> float:
        return self.kinematic_s + self.replay_s

    def response(self, trials: int, model: str | None = None) -> IdentifyResponse:
        legs = [
            [LegCandidateOut(face=c.leg.face, c1=c.leg.c1, c2=c.leg.c2, c3=c.leg.c3, score=c.score) for c in leg]
            for leg in self.legs
        ]
        return IdentifyResponse(
            code=str(self.code),
            certified=self.certified,
            replay_error=self.replay_error,
            threshold=self.threshold,
            replays=self.replays,
            stopped=self.stopped,
            legs=legs,
            trials=trials,
            seconds=self.seconds,
            kinematic_s=self.kinematic_s,
            replay_s=self.replay_s,
            model=model,
        )


def leg_scores(trials: list[Trial], noise: NoiseModel, ground_m: float | None) -> tuple[LegScores, LegScores]:
    """The kinematic stage for legs 1 and 2, each pooled with its mirror and every trial."""
    z_rows = [base_z_rows(t.base_position, t.base_orientation) for t in trials]
    sigma = height_noise_m(noise)
    scores = []
    for leg in (0, 1):
        heights = np.concatenate(
            [right_leg_heights(z, t.joint_positions, leg).reshape(-1, *_CODE_SHAPE) for z, t in zip(z_rows, trials)]
        )
        scores.append(score_heights(heights, sigma, ground_m))
    return scores[0], scores[1]


def best_candidates(scores: LegScores, count: int) -> list[LegCandidate]:
    """The `count` best-scoring candidates of one leg, best first."""
    flat = scores.nll.ravel()
    order = np.argsort(flat, kind="stable")[:count]
    out = []
    for index in order:
        f, c1, c2, c3 = np.unravel_index(index, _CODE_SHAPE)
        out.append(
            LegCandidate(
                LegCode(RIGHT_FACES[f], int(c1), int(c2), int(c3)),
                float(flat[index]),
                float(scores.ground_m.ravel()[index]),
            )
        )
    return out


def _prior_cost(prior: Prior | None, leg1: LegCode, leg2: LegCode) -> float:
    if prior is None:
        return 0.0
    joints = (*leg1.joints, *leg2.joints)
    return -float(
        prior.leg[LEG_PAIRS.index((leg1.face, leg2.face))] + sum(prior.joints[h, c] for h, c in enumerate(joints))
    )


def ranked_codes(
    leg1: list[LegCandidate], leg2: list[LegCandidate], prior: Prior | None
) -> Iterator[tuple[RobotCode, float]]:
    """Valid codes (legs on distinct faces) from the two legs' candidates, best total first,
    each with the ground height its legs were scored at."""
    pairs = [
        (a.score + b.score + _prior_cost(prior, a.leg, b.leg), a, b)
        for a in leg1
        for b in leg2
        if a.leg.face != b.leg.face
    ]
    for _, a, b in sorted(pairs, key=lambda p: p[0]):
        yield RobotCode.from_right_legs(a.leg, b.leg), (a.ground_m + b.ground_m) / 2


def kinematic_candidates(
    trials: list[Trial], settings: IdentifySettings
) -> tuple[list[LegCandidate], list[LegCandidate]]:
    """The kinematic stage: each right leg's COMBINED_PER_LEG best candidates."""
    if not trials:
        raise ValueError("identify needs at least one trial")
    scores1, scores2 = leg_scores(trials, settings.noise, settings.ground_height_m)
    return best_candidates(scores1, COMBINED_PER_LEG), best_candidates(scores2, COMBINED_PER_LEG)


def identify(
    session: PhysicsSession,
    trials: list[Trial],
    settings: IdentifySettings = IdentifySettings(),
    prior: Prior | None = None,
) -> Identification:
    """The configuration that best explains `trials` (one robot), certified where replay
    confirms it; stops at the first certified code or after settings.max_replays."""
    start = time.process_time()
    leg1, leg2 = kinematic_candidates(trials, settings)
    return certify(session, trials, leg1, leg2, settings, prior, time.process_time() - start)


def certify(
    session: PhysicsSession,
    trials: list[Trial],
    leg1: list[LegCandidate],
    leg2: list[LegCandidate],
    settings: IdentifySettings,
    prior: Prior | None,
    kinematic_s: float,
) -> Identification:
    """The answer is the best-ranked code; the replay stage decides whether it is certified.

    It is certified when its replay is within the threshold and unique: the next-ranked
    codes, replayed too (settings.max_replays in all), stray CERTIFY_MARGIN times as far
    and CERTIFY_GAP further or more. Under noise a wrong code can replay within the
    threshold, and a chaotic replay can push the true one out of it; two stages that must
    agree (the geometry ranks it first, physics reproduces it and nothing near it) keep a
    certificate from resting on either alone. Above MAX_CERTIFIED_HEIGHT_NOISE_M of height noise the
    replay cannot tell codes apart and nothing is certified.
    """
    start = time.process_time()
    threshold = certify_threshold(settings.noise)
    certifiable = height_noise_m(settings.noise) <= MAX_CERTIFIED_HEIGHT_NOISE_M
    errors: list[float] = []
    answer: RobotCode | None = None
    for code, ground_m in ranked_codes(leg1, leg2, prior):
        errors.append(
            replay_error(session, code, trials[0].lowered(ground_m), settings.replay_substeps, settings.noise)
        )
        answer = answer or code
        if (
            not certifiable
            or errors[0] > threshold
            or len(errors) >= settings.max_replays
            or (len(errors) > 1 and not _far(errors[-1], errors[0]))
        ):
            break
    assert answer is not None  # 24 x 24 candidates always hold a pair on distinct faces
    certified = (
        certifiable
        and len(errors) == settings.max_replays
        and errors[0] <= threshold
        and all(_far(e, errors[0]) for e in errors[1:])
    )
    stopped = (
        "certified"
        if certified
        else "noise_too_high"
        if not certifiable
        else "over_threshold"
        if errors[0] > threshold
        else "not_unique"
    )
    return Identification(
        answer,
        certified,
        errors[0],
        threshold,
        len(errors),
        stopped,
        (leg1[:REPORTED_PER_LEG], leg2[:REPORTED_PER_LEG]),
        kinematic_s,
        time.process_time() - start,
    )


def _far(other: float, answer: float) -> bool:
    """Another code's replay error is clearly worse than the answer's."""
    return other >= CERTIFY_MARGIN * answer and other >= answer + CERTIFY_GAP
