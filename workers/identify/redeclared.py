"""The camera path's recording declared again along the terms that refused it, and searched again.

Two consistency tests fit a term the declared model lacks: the camera frame's tilt
(camera_tilt) and the camera's lever arm on the body (camera_mount). When one of them
refuses the answer, the recording departs from its declaration along that term, and the
test has measured by how much. A tracking camera whose world frame starts a degree off
gravity, or a mount measured a centimetre off, is then refused for ever, with every answer
right (bench/identify.py --audit, 36 robots: a world tilted 0.5-2 deg 0.00 certified, a
mount 1 / 2 cm off 0.44 / 0.06).

The construction does not ask which departure it was. The recording is declared again
with the measured term taken out (the frame levelled by the fitted tilt, the base moved
by the fitted lever arm), and everything runs again on it as on any recording: the
complete search, every consistency test (the term's own, now with nothing left to find),
the freed ranking (which frees tilt and lever arm for each near rival alike, so a wrong
code whose own tilt was measured is compared with a truth given one too), and a margin
that also pays for the measured terms: fitted on the same recording, k of them buy the
answer up to chi^2_k's 99.9% point / 2 nats by chance (Redeclaration.chance_nats).
A term measured on a first answer is measured on that answer's code: where the departure
is large, that code is wrong and has absorbed part of it (a frame turned 4 deg measured
0.7 deg), so the recording declared with it can refuse again on the same term. The
measurement then goes on from there, the redeclarations composed, up to REDECLARATIONS
times; a recording still refused after them, or refused on anything else, is refused
as it was declared.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from morphid.workers.identify.certificate import Consistency
from morphid.workers.identify.recording import Trial
from scipy import stats
from scipy.spatial.transform import Rotation

REDECLARATIONS = 3  # rounds of measuring a term and searching again
CHANCE_QUANTILE = 0.999  # the measured terms' chance gain is bounded at this quantile of its chi^2


@dataclass(frozen=True)
class Redeclaration:
    """The terms a refusal measured, declared: zeros where a term's test passed."""

    tilt_rad: tuple[float, float]  # the frame turned by this about its x and y (camera_tilt's fit) levels it
    lever_m: tuple[float, float]  # the camera is this far from its declared mount, body x and y (camera_mount's)

    @property
    def parameters(self) -> int:
        return 2 * (any(self.tilt_rad) + any(self.lever_m))

    @property
    def chance_nats(self) -> float:
        """What the measured terms can buy the answer by chance, which its margin pays on top."""
        return float(stats.chi2.ppf(CHANCE_QUANTILE, self.parameters)) / 2.0

    def then(self, more: Redeclaration) -> Redeclaration:
        """This redeclaration, and `more` measured on the recording it declared."""
        turn = Rotation.from_euler("XY", more.tilt_rad) * Rotation.from_euler("XY", self.tilt_rad)
        about_x, about_y, _ = turn.as_euler("XYZ")  # a turn about the vertical moves no height
        lever_x, lever_y = np.add(self.lever_m, more.lever_m)
        return Redeclaration((float(about_x), float(about_y)), (float(lever_x), float(lever_y)))

    def trials(self, recorded: list[Trial]) -> list[Trial]:
        """The recorded trials as the redeclaration says they were: each pose sample's frame
        turned by the tilt, then its base moved by the lever arm in the body's frame."""
        turn = Rotation.from_euler("XY", self.tilt_rad)
        lever = np.array([*self.lever_m, 0.0])
        declared = []
        for trial in recorded:
            orientation = turn * Rotation.from_quat(trial.base_orientation)
            position = turn.apply(trial.base_position) - orientation.apply(lever)
            declared.append(replace(trial, base_position=position, base_orientation=orientation.as_quat()))
        return declared


def redeclaration(consistency: Consistency) -> Redeclaration | None:
    """The terms whose own tests refused the answer, or None where none did (then nothing
    measured says what the recording departs along)."""
    limits = consistency.limits
    tilted = consistency.tilt_nats > limits.tilt_nats and consistency.tilt_rad is not None
    moved = consistency.mount_nats > limits.mount_nats and consistency.mount_error_m is not None
    if not (tilted or moved):
        return None
    return Redeclaration(
        consistency.tilt_rad if tilted else (0.0, 0.0),
        consistency.mount_error_m if moved else (0.0, 0.0),
    )
