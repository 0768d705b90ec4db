"""Does the answer stay ahead of its rivals with every sensor term freed, for it and for them alike?

The margin compares codes under the declared model. A recording that departs from it (one
encoder reading 10 deg off or 30% fast, a camera frame tilted, a mount declared wrong) is
explained by a wrong code that absorbs the departure better than the true code, which was
never given it: bench/identify.py --audit certified three such, 33 to 68 nats ahead, with
every consistency statistic inside its limit. A test per departure (the tilt, the mount)
fits that departure for the answer only, so a wrong code that absorbed it is still
compared with a truth that was never given it.

The construction here does not depend on having seen the departure. Every term a robot's
sensors can carry is freed under a wide prior, for the answer and for each near rival
alike: each encoder's offset and gain (its affine calibration), the camera frame's tilt,
the camera's lever arm, the camera's clock (its lateness and its rate about the answer's,
linearised through the joints' velocities: each code's pairing of the streams is its own,
not the answer's), and the pose's drift as declared. Each code's profile likelihood
is then its best explanation of the recording with all of them, and a departure in the
span of those terms (or near it) is explained by the true code as well as by any other.
Freed, codes a joint step apart come close, and some rival now and then explains a true
recording better than the truth with terms it does not have (true answers of --logs'
covered camera class lead their nearest rival freed by -14.7 to 113 nats, p50 24.6,
against 30-190 declared), so the freed model is no evidence that the answer is right; it
is the evidence that nothing near is better. The certificate asks that no near rival be
ahead freed by 3:1 odds (certificate.FREED_MARGIN_NATS): the audit's three wrong
certificates' true codes led them freed by 7.6, 56.6 and 62.5 nats; the price is 3-5% of
true answers in each covered class, refused.

Also the statistic the answer reports as encoder_nats: the answer's own gain from freeing
its encoders' offsets alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.schemas.world import SUBSTEP_S
from morphid.workers.identify.camera_mount import LEVER_PRIOR_STD_M, lever_columns
from morphid.workers.identify.camera_tilt import TILT_PRIOR_STD_RAD, tilt_columns
from morphid.workers.identify.encoder_offsets import FitLeg, TermPriors, drift_columns, fit_leg, fit_legs, neighbours
from morphid.workers.identify.heights import Frames, base_rows
from morphid.workers.identify.recording import Trial
from morphid.workers.identify.search_result import SearchResult

FREE_OFFSET_STD_RAD = math.radians(15.0)  # wide: any encoder a robot could carry
FREE_GAIN_STD = 0.2  # an encoder's reading per radian turned, less 1: a gear ratio or a scale misread
FREE_CLOCK_STD_S = 0.02  # a rival's lateness about the answer's: the fine pass's steps are 5 ms, and at 20 ms a
# babbling joint (up to ~3 rad/s) turns 0.06 rad, where the linearised height is still within 0.4 mm
FREE_RATE_STD = 0.002  # and its rate about the answer's, s/s: 20 ms ten seconds into a trial, 40 ms at its end
RIVALS_PER_LEG = 12  # each right leg's best candidates after the answer's own, beside its 26 neighbours


@dataclass(frozen=True)
class FreedTerms:
    """Which sensor terms a fit frees, each with its prior's spread (0: kept as declared)."""

    offset_std_rad: float = 0.0
    gain_std: float = 0.0
    tilt_std_rad: float = 0.0
    lever_std_m: float = 0.0
    clock_std_s: float = 0.0
    rate_std: float = 0.0


AS_DECLARED = FreedTerms()
ENCODER_OFFSETS = FreedTerms(offset_std_rad=FREE_OFFSET_STD_RAD)
EVERY_TERM = FreedTerms(
    FREE_OFFSET_STD_RAD, FREE_GAIN_STD, TILT_PRIOR_STD_RAD, LEVER_PRIOR_STD_M, FREE_CLOCK_STD_S, FREE_RATE_STD
)


class FreedFit:
    """Whole codes fitted to one recording with the same terms freed, each leg's heights
    and derivatives computed once for every code that shares it."""

    def __init__(self, trials: list[Trial], priors: TermPriors, freed: FreedTerms) -> None:
        self._trials, self._freed = trials, freed
        self._frames = Frames.placed(trials)
        self._ramps = drift_columns(self._frames, priors.drift_m)
        self._priors = replace(priors, offset_std_rad=max(priors.offset_std_rad, freed.offset_std_rad))
        joints = np.concatenate(self._frames.joints).astype(np.float64)
        self._turned = joints - joints.mean(axis=0)  # a gain scales the angle about the recording's mean
        self._rows = [base_rows(t.base_position, t.base_orientation) for t in trials] if freed.tilt_std_rad else []
        self._lever = lever_columns(self._frames) if freed.lever_std_m else np.zeros((self._frames.count, 0))
        self._clocked = bool(freed.clock_std_s or freed.rate_std)
        if self._clocked:
            self._velocity = np.concatenate(
                [np.gradient(q.astype(np.float64), SUBSTEP_S, axis=0) for q in self._frames.joints]
            )
            self._times = np.concatenate([SUBSTEP_S * np.arange(len(q)) for q in self._frames.joints])
        spreads = [
            (freed.gain_std, len(joints.T)),
            (freed.tilt_std_rad, 2),
            (freed.lever_std_m, 2),
            (freed.clock_std_s, 1),
            (freed.rate_std, 1),
        ]
        self._shared_prior = np.concatenate(
            [np.ones(self._ramps.shape[1])] + [np.full(n, 1.0 / std**2) for std, n in spreads if std]
        )
        self._legs: dict[tuple[int, LegCode], FitLeg] = {}

    def _leg(self, leg: int, code: LegCode) -> FitLeg:
        """Leg `leg` (0..3) as `code`, its shared columns the drift's and each freed term's."""
        key = (leg, code)
        if key not in self._legs:
            fitted = fit_leg(self._frames, leg, code, self._ramps)
            columns = [self._ramps]
            if self._freed.gain_std:
                gains = np.zeros((len(fitted.heights), self._turned.shape[1]))
                own = slice(3 * leg, 3 * leg + 3)
                gains[:, own] = fitted.own * self._turned[:, own]
                columns.append(gains)
            if self._freed.tilt_std_rad:
                columns.append(tilt_columns(self._rows, self._trials, leg, code))
            columns.append(self._lever)
            if self._clocked:
                late = -np.sum(fitted.own * self._velocity[:, 3 * leg : 3 * leg + 3], axis=1)  # m per s late
                if self._freed.clock_std_s:
                    columns.append(late[:, None])
                if self._freed.rate_std:
                    columns.append((late * self._times)[:, None])
            self._legs[key] = replace(fitted, shared=np.hstack(columns))
        return self._legs[key]

    def nll(self, code: RobotCode) -> float:
        """The code's profile negative log-likelihood with the freed terms fitted."""
        legs = [self._leg(k, leg) for k, leg in enumerate(code.legs)]
        return fit_legs(legs, self._shared_prior, self._priors).nll


def encoder_test(trials: list[Trial], code: RobotCode, priors: TermPriors) -> float:
    """How much better the answer fits with each encoder's offset freed; trials on the
    joints' clock. Encoders as declared explain a true recording as well as freed ones do,
    within what twelve more parameters buy by chance; one joint reading wrong does not."""
    return FreedFit(trials, priors, AS_DECLARED).nll(code) - FreedFit(trials, priors, ENCODER_OFFSETS).nll(code)


def near_rivals(result: SearchResult) -> list[RobotCode]:
    """The codes that differ from the answer in one right leg (with its mirror): that leg's
    RIVALS_PER_LEG best candidates and the 26 neighbours of the answer's, where a departure
    absorbed by a joint step or by a twist against a mount is found."""
    answer = result.code.legs[:2]
    rivals: dict[str, RobotCode] = {}
    for k, candidates in enumerate(result.legs):
        own, other = answer[k], answer[1 - k]
        legs = [c.leg for c in candidates[: RIVALS_PER_LEG + 1]] + neighbours(own)
        for leg in legs:
            if leg != own and leg.face != other.face:
                code = RobotCode.from_right_legs(*((leg, other) if k == 0 else (other, leg)))
                rivals.setdefault(str(code), code)
    return list(rivals.values())


@dataclass(frozen=True)
class FreedMargin:
    nats: float  # the best near rival's freed negative log-likelihood less the answer's
    rival: RobotCode | None  # that rival


def lead_over_near_rivals(result: SearchResult, freed_nll: Callable[[RobotCode], float]) -> FreedMargin:
    """The answer's lead over its near rivals, each scored by freed_nll (a code's negative
    log-likelihood with the freed terms fitted for it), the answer alike: either path's."""
    own = freed_nll(result.code)
    scored = [(freed_nll(code) - own, code) for code in near_rivals(result)]
    nats, rival = min(scored, key=lambda s: s[0], default=(math.inf, None))
    return FreedMargin(nats, rival)


def freed_margin(result: SearchResult, priors: TermPriors) -> FreedMargin:
    """The answer's lead over its near rivals with every sensor term freed for each; trials
    on the answer's clock."""
    return lead_over_near_rivals(result, FreedFit(result.trials, priors, EVERY_TERM).nll)
