"""What a search found, on either path: the one result type the certificate reads.

The camera path (camera_search) and the IMU path (imu_search) search differently, for
good reasons, but each ends with the same things: the answer, how far ahead of every
rival it looked for it is (the margin, and whether that rival set is complete), each
right leg's best candidates, and the sensor terms it fitted for the answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.workers.identify.recording import Trial

REPORTED_PER_LEG = 5  # each leg's best candidates an answer reports


@dataclass(frozen=True)
class LegCandidate:
    leg: LegCode
    score: float  # negative log-likelihood, lower is better
    ground_m: float  # the ground height it was scored at (0 without a position: the lowest point is the ground)
    offsets_rad: np.ndarray | None = None  # (2, 3) its fitted encoder offsets: the leg's, then its mirror leg's


@dataclass(frozen=True)
class FittedTerms:
    """The sensor terms fitted for the answer (schemas.world's sensor model)."""

    time_offset_s: float = 0.0  # how late the pose stream ran against the joints at row 0
    clock_rate: float = 0.0  # and how much later every second after, s/s
    encoder_corrections_rad: np.ndarray | None = None  # (12,) added to the recorded angles, JOINT_NAMES order
    imu_mount_tilt_rad: np.ndarray | None = None  # the IMU's tilt about the body's x and y (and its drift)
    ground_m: float = 0.0  # the ground the answer's legs were scored at

    @property
    def encoder_offsets_rad(self) -> tuple[float, ...] | None:
        """The offsets as a reading carries them: a reading is the angle plus its offset."""
        return None if self.encoder_corrections_rad is None else tuple(-float(o) for o in self.encoder_corrections_rad)


@dataclass(frozen=True)
class SearchResult:
    code: RobotCode
    margin_nats: float  # the best rival's score less the answer's
    complete: bool  # every code the margin claims to cover was scored as the answer was
    legs: tuple[list[LegCandidate], list[LegCandidate]]  # legs 1 and 2's best candidates, best first
    terms: FittedTerms = field(default_factory=FittedTerms)
    trials: list[Trial] = field(default_factory=list)  # on the answer's clock (the camera's pairing), as recorded
    placed: bool = True  # the candidates were placed in the camera's world; False: relative to the base (an IMU)

    def corrected_trials(self) -> list[Trial]:
        """The trials with the fitted encoder offsets taken out of the joint angles."""
        corrections = self.terms.encoder_corrections_rad
        if corrections is None:
            return self.trials
        return [t.corrected(corrections) for t in self.trials]
