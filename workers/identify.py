"""identify: a robot's exact configuration from its recording, with no trained model.

The kinematic stage (contact_scoring) ranks all 10,368 candidates of each right leg by
how their geometry meets the ground over every frame, after pairing the pose and joint
streams on one clock (time_alignment). The answer is the best-ranked code. It is certified
when two things hold:

- it is **consistent** (consistency, frame_tilt): it fits the recording as the world
  model says the true code must in any world it covers (on the ground in every frame,
  never through it, in a level frame). A recording that departs from the model in a way
  the model does not cover fails here, and nothing is certified, however far ahead the
  answer is;
- the evidence rules out every other code: its likelihood margin over the next-best code
  of a complete candidate set (**geometry**, which needs no dynamics), or, when the
  settings say the world is the simulator's, a physics replay (**replay**) that
  reproduces the recording within what the noise explains while the next-ranked codes'
  replays stray.

Geometry reads poses and angles only, so it holds when the friction, masses and motors are
not the simulator's; a replay only holds in the simulator's world. An optional prior (a
classifier's per-head log-probabilities) reorders the combinations.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import NUM_JOINTS, RIGHT_FACES
from morphid.schemas.identify import IdentifyResponse, IdentifySettings, LegCandidateOut
from morphid.schemas.morphology import LEG_PAIRS, LegCode, RobotCode
from morphid.workers.consistency import Consistency, check
from morphid.workers.contact_scoring import CODE_SHAPE, LegScores, base_z_rows, height_noise_m, leg_scores
from morphid.workers.encoder_offsets import (
    REFIT_GAP_NATS_PER_FRAME,
    REFIT_MAX_PER_LEG,
    REFIT_MIN_PER_LEG,
    neighbours,
    refit,
)
from morphid.workers.frame_tilt import tilt_test
from morphid.workers.replay import Trial, certify_threshold, replay_error
from morphid.workers.sim import PhysicsSession
from morphid.workers.time_alignment import coarse_offset, refine_offset

REPORTED_PER_LEG = 5
COMBINED_PER_LEG = 24  # each leg's best candidates that are paired into codes
MARGIN_NATS = 30.0  # the next code's kinematic score over the answer's, for geometry to certify (bench/identify.py)
RESCORE_S = 0.015  # the fine time offset this far from the coarse one: the kinematic stage is run again there
CERTIFY_MARGIN = 1.5  # the next codes' replay error over the answer's, at least ...
CERTIFY_GAP = (
    1.0  # ... and this much more, in noise units: under heavy noise every code replays at ~1 (bench/identify.py)
)
MAX_CERTIFIED_HEIGHT_NOISE_M = 0.008  # replay and geometry measured sound up to 2x camera noise (7 mm), not at 4x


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
    offsets_rad: np.ndarray | None = None  # (2, 3) its fitted encoder offsets: the leg's, then its mirror leg's


@dataclass(frozen=True)
class KinematicSearch:
    """What the kinematic stage found: the trials on one clock and each right
    leg's best candidates (COMBINED_PER_LEG, or those refitted with encoder offsets)."""

    trials: list[Trial]  # aligned: the pose moved by time_offset_s
    legs: tuple[list[LegCandidate], list[LegCandidate]]
    complete: bool  # every candidate the grid ranked near the best was scored as the answer was
    time_offset_s: float
    recorded: list[Trial]  # as recorded, for the replay

    def corrected(self, leg1: LegCandidate, leg2: LegCandidate) -> list[Trial]:
        """The trials with the encoder offsets that legs 1 and 2's candidates fitted
        taken out of the joint angles (as they are, where none were fitted)."""
        if leg1.offsets_rad is None or leg2.offsets_rad is None:
            return self.trials
        return [_without_offsets(t, encoder_offsets(leg1, leg2)) for t in self.trials]


def encoder_offsets(leg1: LegCandidate, leg2: LegCandidate) -> np.ndarray:
    """(12,) corrections to the joint angles, JOINT_NAMES order (legs 1, 2, 3, 4), from the
    right legs' candidates (legs 3 and 4 are their mirrors)."""
    return np.concatenate([leg1.offsets_rad[0], leg2.offsets_rad[0], leg2.offsets_rad[1], leg1.offsets_rad[1]])


def _without_offsets(trial: Trial, corrections: np.ndarray) -> Trial:
    return Trial(trial.targets, trial.base_position, trial.base_orientation, trial.joint_positions + corrections)


@dataclass(frozen=True)
class Identification:
    code: RobotCode
    certified: bool
    evidence: tuple[str, ...]  # "geometry", "replay", "proprioception": what certified it
    stopped: str  # "certified", "inconsistent", "not_unique", "noise_too_high"; with replays also "over_threshold"
    time_offset_s: float
    encoder_offsets_rad: tuple[float, ...] | None  # (12,) fitted, JOINT_NAMES order, where offsets were declared
    margin_nats: float
    consistency: Consistency
    replay_error: float | None  # normalised; None when no replay ran
    threshold: float | None
    replays: int
    legs: tuple[list[LegCandidate], list[LegCandidate]]  # the best REPORTED_PER_LEG of legs 1 and 2
    kinematic_s: float
    replay_s: float
    tilt_rad: tuple[float, ...] | None = None  # the IMU tilt fitted without a base position (imu_tilt)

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
            evidence=list(self.evidence),
            stopped=self.stopped,
            time_offset_s=self.time_offset_s,
            encoder_offsets_rad=None if self.encoder_offsets_rad is None else list(self.encoder_offsets_rad),
            margin_nats=self.margin_nats,
            support_rms=self.consistency.support_rms,
            below_fraction=self.consistency.below_fraction,
            tilt_nats=self.consistency.tilt_nats,
            replay_error=self.replay_error,
            threshold=self.threshold,
            replays=self.replays,
            legs=legs,
            trials=trials,
            seconds=self.seconds,
            kinematic_s=self.kinematic_s,
            replay_s=self.replay_s,
            imu_tilt_rad=None if self.tilt_rad is None else list(self.tilt_rad),
            model=model,
        )


def best_candidates(scores: LegScores, count: int) -> list[LegCandidate]:
    """The `count` best-scoring candidates of one leg, best first."""
    flat = scores.nll.ravel()
    order = np.argsort(flat, kind="stable")[:count]
    out = []
    for index in order:
        f, c1, c2, c3 = np.unravel_index(index, CODE_SHAPE)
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


def _pairs(
    leg1: list[LegCandidate], leg2: list[LegCandidate], prior: Prior | None
) -> list[tuple[float, LegCandidate, LegCandidate]]:
    """Valid combinations (legs on distinct faces), best total first."""
    pairs = [
        (a.score + b.score + _prior_cost(prior, a.leg, b.leg), a, b)
        for a in leg1
        for b in leg2
        if a.leg.face != b.leg.face
    ]
    return sorted(pairs, key=lambda p: p[0])


def ranked_codes(
    leg1: list[LegCandidate], leg2: list[LegCandidate], prior: Prior | None
) -> Iterator[tuple[RobotCode, float]]:
    """Valid codes from the two legs' candidates, best total first, each with the ground
    height its legs were scored at."""
    for _, a, b in _pairs(leg1, leg2, prior):
        yield RobotCode.from_right_legs(a.leg, b.leg), (a.ground_m + b.ground_m) / 2


def _answer(legs: tuple[list[LegCandidate], list[LegCandidate]], prior: Prior | None) -> tuple[LegCandidate, ...]:
    _, a, b = _pairs(*legs, prior)[0]
    return a, b


def margin_nats(legs: tuple[list[LegCandidate], list[LegCandidate]], answer: RobotCode) -> float:
    """How much worse the best other code scores than the answer, kinematics alone."""
    costs = {str(RobotCode.from_right_legs(a.leg, b.leg)): a.score + b.score for _, a, b in _pairs(*legs, prior=None)}
    own = costs.pop(str(answer))
    return min(costs.values()) - own


def ranking_noise_m(settings: IdentifySettings) -> float:
    """The height noise the candidate grid is ranked with: declared encoder offsets widen
    it, so that the true leg stays among the few that are refitted with offsets (all 112
    legs in the top 5 at 1 deg, against 20 ranked 12th to 21st at the per-frame noise)."""
    return height_noise_m(settings.noise, settings.encoder_offset_std_rad)


def _candidates(
    trials: list[Trial], settings: IdentifySettings
) -> tuple[tuple[list[LegCandidate], list[LegCandidate]], bool]:
    """Each right leg's best candidates, and whether they are complete. Without encoder
    offsets the grid scores every candidate as it scores the answer. With them declared,
    the candidates the grid ranks within REFIT_GAP_NATS_PER_FRAME of its best (at least
    REFIT_MIN_PER_LEG, at most REFIT_MAX_PER_LEG: past that the set is incomplete) are
    refitted with offsets of their own and ranked by that, then the neighbours of the
    best, and of the best among those, until the best stays. A fixed dozen missed true
    legs the grid ranked 22nd to 109th among near ties, and a margin over a set that
    leaves the truth out certified a wrong code; the neighbours are where offsets make
    codes alike (a mount turned one step and a twist turned back one step read the same
    within a degree or two)."""
    scores = leg_scores(trials, ranking_noise_m(settings), settings.ground_height_m)
    if settings.encoder_offset_std_rad == 0.0:
        return (best_candidates(scores[0], COMBINED_PER_LEG), best_candidates(scores[1], COMBINED_PER_LEG)), True
    z_rows = [base_z_rows(t.base_position, t.base_orientation) for t in trials]
    joints = [t.joint_positions for t in trials]
    reach = REFIT_GAP_NATS_PER_FRAME * sum(len(z) for z in z_rows)
    (leg1, complete1), (leg2, complete2) = (
        _refitted(s, functools.partial(_fitted, z_rows, joints, leg, settings), reach) for leg, s in enumerate(scores)
    )
    return (leg1, leg2), complete1 and complete2


def _fitted(
    z_rows: list[np.ndarray], joints: list[np.ndarray], leg: int, settings: IdentifySettings, code: LegCode
) -> LegCandidate:
    """Right leg `leg` as `code`, refitted with encoder offsets of its own."""
    sigma, spread = height_noise_m(settings.noise), settings.encoder_offset_std_rad
    r = refit(z_rows, joints, leg, code, sigma, settings.ground_height_m, spread, settings.pose_drift_m)
    return LegCandidate(code, r.nll, r.ground_m, r.offsets_rad)


def _refitted(
    grid_scores: LegScores, fitted: Callable[[LegCode], LegCandidate], reach: float
) -> tuple[list[LegCandidate], bool]:
    """One leg's refitted candidates, best first, and whether every one the grid ranked
    within `reach` of its best is among them."""
    grid = best_candidates(grid_scores, REFIT_MAX_PER_LEG + 1)
    near = sum(c.score <= grid[0].score + reach for c in grid)
    ranked = {c.leg: fitted(c.leg) for c in grid[: min(max(near, REFIT_MIN_PER_LEG), REFIT_MAX_PER_LEG)]}
    best = None
    while (top := min(ranked.values(), key=lambda c: c.score).leg) != best:
        best = top
        ranked |= {code: fitted(code) for code in neighbours(best) if code not in ranked}
    return sorted(ranked.values(), key=lambda c: c.score), near <= REFIT_MAX_PER_LEG


def kinematic_search(trials: list[Trial], settings: IdentifySettings) -> KinematicSearch:
    """The kinematic stage with the streams paired on one clock: the time offset given,
    or estimated coarse over the whole grid, refined on the answer, and the stage run
    again when the refinement moved it further than RESCORE_S."""
    if not trials:
        raise ValueError("identify needs at least one trial")
    sigma, ground = ranking_noise_m(settings), settings.ground_height_m
    offset, limit = settings.time_offset_s, settings.max_time_offset_s
    estimate = offset is None and limit > 0.0
    if offset is None:
        offset = coarse_offset(trials, sigma, ground, limit) if estimate else 0.0
    aligned = [t.aligned(offset) for t in trials]
    search = KinematicSearch(aligned, *_candidates(aligned, settings), offset, trials)
    if not estimate:
        return search
    leg1, leg2 = _answer(search.legs, None)
    corrections = np.zeros(NUM_JOINTS) if leg1.offsets_rad is None else encoder_offsets(leg1, leg2)
    answer = RobotCode.from_right_legs(leg1.leg, leg2.leg)
    fine = refine_offset(
        [_without_offsets(t, corrections) for t in trials],
        answer,
        height_noise_m(settings.noise),
        ground,
        offset,
        limit,
    )
    aligned = [t.aligned(fine) for t in trials]
    legs, complete = (
        _candidates(aligned, settings) if abs(fine - offset) > RESCORE_S else (search.legs, search.complete)
    )
    return KinematicSearch(aligned, legs, complete, fine, trials)


def identify(
    session: PhysicsSession,
    trials: list[Trial],
    settings: IdentifySettings = IdentifySettings(),
    prior: Prior | None = None,
) -> Identification:
    """The configuration that best explains `trials` (one robot), and whether it is
    certified; from orientation and joints alone where the trials hold no base position
    or the settings say to ignore it."""
    if settings.ignore_base_position or any(t.base_position is None for t in trials):
        from morphid.workers.proprioceptive_identify import identify_without_position  # it builds on this module

        return identify_without_position(trials, settings)
    start = time.process_time()
    search = kinematic_search(trials, settings)
    return certify(session, search, settings, prior, time.process_time() - start)


@dataclass(frozen=True)
class _Replays:
    certified: bool
    stopped: str
    error: float
    threshold: float
    count: int


def certify(
    session: PhysicsSession,
    search: KinematicSearch,
    settings: IdentifySettings,
    prior: Prior | None,
    kinematic_s: float,
) -> Identification:
    """The answer is the best-ranked code; it is certified when it is consistent and
    either its margin (geometry) or, in the simulator's world, its replay rules out the rest."""
    start = time.process_time()
    leg1, leg2 = _answer(search.legs, prior)
    answer, ground_m = RobotCode.from_right_legs(leg1.leg, leg2.leg), (leg1.ground_m + leg2.ground_m) / 2
    margin = margin_nats(search.legs, answer)
    offsets = None if leg1.offsets_rad is None else encoder_offsets(leg1, leg2)
    chi2 = 0.0 if offsets is None else _offsets_chi2(offsets, settings)
    sigma = height_noise_m(settings.noise)
    spread, drift = settings.encoder_offset_std_rad, settings.pose_drift_m
    tilt = tilt_test(search.trials, answer, sigma, settings.ground_height_m, spread, drift)
    consistency = check(search.corrected(leg1, leg2), answer, sigma, ground_m, drift, chi2, tilt.nats)
    replays = _replay(session, search, settings, prior) if settings.dynamics == "simulator" else None
    certifiable = _certifiable(settings)
    evidence = tuple(
        name
        for name, holds in (
            ("geometry", margin >= MARGIN_NATS and search.complete),
            ("replay", replays is not None and replays.certified),
        )
        if holds and consistency.consistent and certifiable
    )
    stopped = (
        "inconsistent"
        if not consistency.consistent
        else "certified"
        if evidence
        else "noise_too_high"
        if not certifiable
        else replays.stopped
        if replays is not None and replays.stopped != "certified"
        else "not_unique"
    )
    return Identification(
        answer,
        bool(evidence),
        evidence,
        stopped,
        search.time_offset_s,
        None if offsets is None else tuple(-float(o) for o in offsets),  # a reading is the angle plus its offset
        margin,
        consistency,
        None if replays is None else replays.error,
        None if replays is None else replays.threshold,
        0 if replays is None else replays.count,
        (search.legs[0][:REPORTED_PER_LEG], search.legs[1][:REPORTED_PER_LEG]),
        kinematic_s,
        time.process_time() - start,
    )


def _replay(
    session: PhysicsSession, search: KinematicSearch, settings: IdentifySettings, prior: Prior | None
) -> _Replays:
    """The replay evidence: the best-ranked code replays within the threshold and is
    unique, the next-ranked codes (settings.max_replays in all) straying CERTIFY_MARGIN
    times as far and CERTIFY_GAP further or more. Under noise a wrong code can replay
    within the threshold, and a chaotic replay can push the true one out of it, so the
    geometry must rank the code first too."""
    threshold = certify_threshold(settings.noise)
    certifiable = _certifiable(settings)
    trial = search.recorded[0].pose_on_joint_clock(search.time_offset_s)
    errors: list[float] = []
    for code, ground_m in ranked_codes(*search.legs, prior):
        errors.append(replay_error(session, code, trial.lowered(ground_m), settings.replay_substeps, settings.noise))
        if (
            not certifiable
            or errors[0] > threshold
            or len(errors) >= settings.max_replays
            or (len(errors) > 1 and not _far(errors[-1], errors[0]))
        ):
            break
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
    return _Replays(certified, stopped, errors[0], threshold, len(errors))


def _certifiable(settings: IdentifySettings) -> bool:
    """Above MAX_CERTIFIED_HEIGHT_NOISE_M of height noise neither the replay nor the margin
    tells codes apart soundly: at 4x camera noise (13.5 mm) replays of wrong codes came as
    close as the truth's, and geometry certified 1 robot of 94, wrongly, at 33 nats
    (bench/identify.py --world, seed 3509468047), so nothing is certified there."""
    return height_noise_m(settings.noise) <= MAX_CERTIFIED_HEIGHT_NOISE_M


def _offsets_chi2(offsets: np.ndarray, settings: IdentifySettings) -> float:
    return float(np.sum((offsets / settings.encoder_offset_std_rad) ** 2))


def _far(other: float, answer: float) -> bool:
    """Another code's replay error is clearly worse than the answer's."""
    return other >= CERTIFY_MARGIN * answer and other >= answer + CERTIFY_GAP
