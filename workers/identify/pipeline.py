"""identify, stage by stage: the recording searched, the answer certified, the answer made.

Which path a recording takes depends on what it holds: with the camera's base position
the candidates are ranked in the world (camera_search), without it (an IMU and
encoders) relative to the base (imu_search). Both searches return a SearchResult, both
are checked for consistency by the certificate, and one verdict (certificate.verdict)
says what the evidence certifies:

- camera: **geometry**, the margin over every other code of a complete refitted set,
  which needs no dynamics; or, when the settings say the world is the simulator's, a
  physics **replay** that reproduces the recording while the next-ranked codes' stray.
  Neither is sound above MAX_CERTIFIED_HEIGHT_NOISE_M;
- IMU: **proprioception**, the margin over every rival the search scored.

A camera answer refused by a test that measured a term the declaration lacks (the
frame's tilt, the mount's lever arm) is searched and certified again on the recording
declared with that term (redeclared), a few rounds at most; an answer found so stands
only if it is certified, and says what was redeclared.

The settings' noise is read once, into a HeightNoise every stage asks.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from morphid.schemas.identify import IdentifySettings, Stopped
from morphid.workers.identify import camera_search, imu_search
from morphid.workers.identify.answer import Identification
from morphid.workers.identify.certificate import (
    FREED_MARGIN_NATS,
    GEOMETRY_MARGIN_NATS,
    PROPRIOCEPTIVE_MARGIN_NATS,
    camera_consistency,
    imu_consistency,
    verdict,
)
from morphid.workers.identify.encoder_offsets import TermPriors
from morphid.workers.identify.freed_rivals import freed_margin
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.imu_freed_rivals import imu_freed_margin
from morphid.workers.identify.prior import Prior
from morphid.workers.identify.recording import Trial
from morphid.workers.identify.redeclared import REDECLARATIONS, Redeclaration, redeclaration
from morphid.workers.identify.replay import replay_evidence
from morphid.workers.identify.search_result import SearchResult
from morphid.workers.sim import PhysicsSession


def identify(
    session: PhysicsSession,
    trials: list[Trial],
    settings: IdentifySettings = IdentifySettings(),
    prior: Prior | None = None,
) -> Identification:
    """The configuration that best explains `trials` (one robot), and whether it is
    certified; from orientation and joints alone where the trials hold no base position
    or the settings say to ignore it (a prior then orders nothing: it reorders the
    camera path's combined codes)."""
    check_trials(trials, settings)
    noise = HeightNoise.of(settings)
    start = time.process_time()
    if settings.ignore_base_position or any(t.base_position is None for t in trials):
        return _without_position(imu_search.search(trials, settings, noise), settings, noise, start)
    result = camera_search.search(trials, settings, noise, prior)
    declared = _with_position(session, trials, result, settings, noise, prior, start)
    answer, redeclared = declared, None
    for _ in range(REDECLARATIONS):
        measured = redeclaration(answer.consistency) if answer.stopped is Stopped.INCONSISTENT else None
        if measured is None:
            break
        redeclared = measured if redeclared is None else redeclared.then(measured)
        levelled = redeclared.trials(trials)
        again = camera_search.search(levelled, settings, noise, prior)
        answer = _with_position(session, levelled, again, settings, noise, prior, start, redeclared)
        if answer.certified:
            return answer
    if answer is declared:
        return declared
    return replace(declared, kinematic_s=time.process_time() - start - declared.replay_s)


def check_trials(trials: list[Trial], settings: IdentifySettings) -> None:
    """ValueError naming what the trials lack for these settings, before any work."""
    if not trials:
        raise ValueError("identify needs at least one trial")
    if settings.dynamics == "simulator" and not all(np.isfinite(t.targets).all() for t in trials):
        raise ValueError("dynamics 'simulator' replays the commanded targets, and the recording holds none")


def _with_position(
    session: PhysicsSession,
    recorded: list[Trial],
    result: SearchResult,
    settings: IdentifySettings,
    noise: HeightNoise,
    prior: Prior | None,
    start_s: float,
    redeclared: Redeclaration | None = None,
) -> Identification:
    """The camera path's answer certified: consistent, and its margin (geometry, at the
    noise the recording has, which the freed ranking must not overturn; on a redeclared
    recording also paying for what the redeclaration measured) or, in the simulator's
    world, its replay rules out the rest. start_s: the process time the search began at."""
    consistency = camera_consistency(result, settings, noise)
    certifiable = noise.camera_certifiable
    threshold = GEOMETRY_MARGIN_NATS + (0.0 if redeclared is None else redeclared.chance_nats)
    ahead = result.margin_nats / consistency.noise_scale >= threshold and result.complete
    freed = freed_margin(result, TermPriors.of(settings, noise)) if ahead and consistency.consistent else None
    kinematic_s = time.process_time() - start_s
    replay = None
    if settings.dynamics == "simulator":
        replay = replay_evidence(session, recorded, result, settings, certifiable, prior)
    evidence = (
        ("geometry", ahead and freed is not None and freed.nats >= FREED_MARGIN_NATS),
        ("replay", replay is not None and replay.certified),
    )
    said = verdict(consistency, certifiable, evidence, replay is not None and replay.strayed)
    replay_s = time.process_time() - start_s - kinematic_s
    return Identification(result, consistency, said, replay, kinematic_s, replay_s, freed, redeclared)


def _without_position(
    result: SearchResult, settings: IdentifySettings, noise: HeightNoise, start_s: float
) -> Identification:
    """The IMU path's answer certified: consistent, its margin, at the evidence the
    recording holds, ruling out every rival, and no near rival ahead with the IMU's tilt
    freed for each (imu_freed_rivals)."""
    consistency = imu_consistency(result, settings, noise)
    ahead = result.margin_nats / consistency.noise_scale >= PROPRIOCEPTIVE_MARGIN_NATS
    freed = imu_freed_margin(result, settings, noise) if ahead and consistency.consistent else None
    evidence = (("proprioception", freed is not None and freed.nats >= FREED_MARGIN_NATS),)
    said = verdict(consistency, True, evidence, False)
    return Identification(result, consistency, said, None, time.process_time() - start_s, 0.0, freed)
