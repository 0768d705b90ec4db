"""Is the tracking camera where the stream map says? A test the consistency check asks of the answer.

A tracking camera reports its own pose, and the stream map's mount moves it to the body
centre. A mount declared d wrong (in the body's frame) puts the centre at p + R d, so
every foot's height moves by R's third row times d: nothing on a level body, and more as
it rolls and pitches (5 cm at 3 deg is 2.6 mm, a camera's noise, in every frame and in
step with the motion). A wrong code can absorb that where the true one cannot, and one
was certified so (bench/identify.py --logs, a first run). The test fits the answer twice,
its encoder offsets and drift either way, once at the declared mount and once with a
lever arm of its own about the body's x and y (its vertical part raises the whole robot,
which the fitted ground already takes); a declared mount explains a true recording as
well as a moved one does, within what two more parameters buy by chance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from morphid.schemas.morphology import RobotCode
from morphid.workers.identify.encoder_offsets import TermPriors, with_shared_terms
from morphid.workers.identify.heights import Frames
from morphid.workers.identify.recording import Trial

LEVER_PRIOR_STD_M = 0.1  # wide: anywhere on the body


@dataclass(frozen=True)
class MountTest:
    nats: float  # the moved mount's negative log-likelihood below the declared one's
    error_m: tuple[float, float]  # the fitted lever arm: where the camera is less where it was declared, body x y


def lever_columns(frames: Frames) -> np.ndarray:
    """(F, 2) derivatives of every foot's height by a lever arm along the body's x and y:
    a lever arm d raises every foot by R[2, :2] d, so the fit takes it out."""
    return -np.concatenate(frames.z_rows).astype(np.float64)[:, :2]


def mount_test(trials: list[Trial], code: RobotCode, priors: TermPriors) -> MountTest:
    """The answer's four legs fitted at the declared mount and at one of their own; trials
    on the joints' clock."""
    frames = Frames.placed(trials)
    lever = [lever_columns(frames)] * len(code.legs)
    gain, fitted = with_shared_terms(frames, code, priors, lever, np.full(2, 1.0 / LEVER_PRIOR_STD_M**2))
    return MountTest(gain, (float(fitted[0]), float(fitted[1])))
