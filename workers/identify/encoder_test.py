"""Do the encoders read as declared? A statistic the answer reports, not yet a limit.

One joint that reads wrong (an offset nobody declared, a gain off) moves one leg's foot
in every frame, and a wrong code can absorb it where the true one cannot: three wrong
answers were certified so in bench/identify.py --audit's first run, every consistency
statistic inside its limit. The statistic fits the answer twice, its drift either way,
once with the encoders as declared (their declared spread, or none) and once with an
offset of its own on each of the 12 joints under a wide prior: encoders as declared
explain a true recording as well as freed ones do, within what twelve more parameters
buy by chance. Those three wrong answers gained 38.9, 83.8 and 134.4 nats, true answers
0.9-29.3 (13 robots): too close for a limit until the covered classes' distribution is
measured (issue #34), so the answer reports it and refuses nothing by it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.workers.identify.encoder_offsets import TermPriors, drift_columns, fit_leg, fit_legs
from morphid.workers.identify.heights import Frames
from morphid.workers.identify.recording import Trial

FREE_OFFSET_STD_RAD = math.radians(15.0)  # wide: any encoder a robot could carry


def encoder_test(trials: list[Trial], code: RobotCode, priors: TermPriors) -> float:
    """How much better the answer fits with each encoder's offset freed; trials on the joints' clock."""
    frames = Frames.placed(trials)
    ramps = drift_columns(frames, priors.drift_m)
    legs = [fit_leg(frames, k, leg, ramps) for k, leg in enumerate(code.legs)]
    drift_prior = np.ones(ramps.shape[1])
    declared = fit_legs(legs, drift_prior, priors)
    freed = fit_legs(legs, drift_prior, replace(priors, offset_std_rad=max(priors.offset_std_rad, FREE_OFFSET_STD_RAD)))
    return declared.nll - freed.nll
