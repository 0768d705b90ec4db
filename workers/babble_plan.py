"""The babble plan: what a robot must play to babble as morphid's recordings were made.

identify and the classifier were measured on robots babbling spec 3.2's sine gait: from
a rest posture, one gait cycle after another, each sub-step (SUBSTEP_S) commanding its
targets. A real robot plays that plan at its servos' control rate, holding each sub-step's
targets for the whole sub-step, so a plan at a rate R holds target row floor(t / SUBSTEP_S)
at every sample t = 0, 1/R, ...; the schedule itself (a row per sub-step) comes with it.
The draws are babbling's own (trial k from rng_for(seed, BABBLING, 0, 0, k)), so the same
seed plays the trials workers.babbling records for a robot at address (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import TARGET_SCALE_RAD
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.world import SUBSTEP_S
from morphid.workers.babbling import trial_plan

ADDRESS = (0, 0)  # the plan's robot, in babbling's draws


@dataclass(frozen=True)
class PlannedTrial:
    gait_parameters: np.ndarray  # (steps, 10), schemas.gait's units
    targets: np.ndarray  # (T, 12) normalised, row k commanded from k * SUBSTEP_S for one sub-step

    def at_rate(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
        """Sample times (s from the trial's start) and targets in rad, held per sub-step."""
        end = len(self.targets) * SUBSTEP_S
        times = np.arange(0.0, end - 1e-9, 1.0 / rate_hz)
        rows = np.minimum(np.floor(times / SUBSTEP_S + 1e-9).astype(int), len(self.targets) - 1)
        return times, self.targets[rows].astype(np.float64) * TARGET_SCALE_RAD


@dataclass(frozen=True)
class BabblePlan:
    rest_rad: np.ndarray  # (12,) the posture every trial starts from, JOINT_NAMES order
    seed: int
    trials: list[PlannedTrial]


def babble_plan(rest_rad: np.ndarray, settings: BabblingSettings, seed: int) -> BabblePlan:
    """settings.trials trials around the rest posture, drawn as babbling draws them."""
    rest = np.asarray(rest_rad, np.float64)
    if rest.shape != (12,) or not np.isfinite(rest).all() or np.abs(rest).max() > TARGET_SCALE_RAD:
        raise ValueError(f"a rest posture is 12 finite angles within +-{TARGET_SCALE_RAD:.4f} rad (+-60 deg)")
    trials = []
    for k in range(settings.trials):
        parameters, _, targets = trial_plan(
            rest / TARGET_SCALE_RAD, settings, rng_for(seed, Purpose.BABBLING, *ADDRESS, k)
        )
        trials.append(PlannedTrial(parameters, targets))
    return BabblePlan(rest, seed, trials)
