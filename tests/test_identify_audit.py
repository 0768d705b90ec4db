"""The audit's wrong certificates, rebuilt: one joint read wrong, which a wrong code absorbed,
and an IMU mounted tilted and declared level, which a wrong code leant with.

bench/identify.py --audit's first run (seed 3337099381) certified this robot's recording
wrong twice: one encoder reading 30% fast (49.8 nats ahead) and one reading 10 deg off
with no offsets declared (67.7 nats), every consistency statistic inside its limit. The
cases are rebuilt exactly as the bench builds them (its robot, world, loggers and
departure), and each departure is swept from small to large: at no size is a wrong code
certified, and at the sizes that fooled the declared margin the freed ranking names the
true code (freed_rivals), whichever check refuses first (the gain 30% off also reads
noisier than declared: certificate.Consistency.noise_scale).
"""

from __future__ import annotations

import pytest
from morphid.schemas.identify import Stopped
from morphid.schemas.seeding import Purpose, rng_for
from morphid.workers.identify.certificate import FREED_MARGIN_NATS, GEOMETRY_MARGIN_NATS, PROPRIOCEPTIVE_MARGIN_NATS
from morphid.workers.identify.encoder_offsets import TermPriors
from morphid.workers.identify.freed_rivals import freed_margin
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.imu_freed_rivals import imu_freed_margin
from morphid.workers.sampling import filtered_draws

from bench.identify_audit import DEPARTURES, departure_stream
from bench.identify_logs import Job, identify_bag, robot_trace
from tests.robot_logs import Loggers, make_logs, write_ros2

AUDIT_SEED = 3337099381  # bench/identify.py --audit's first run
AUDIT_ROBOT, AUDIT_DRAW = 13, 27  # its robot 13 (10_4_8_5_...), the 27th draw of its sampling stream
FOOLED_AT = {"one joint's encoder gain wrong": 30.0, "one joint's encoder offset undeclared": 10.0}


@pytest.fixture(scope="module")
def robot(session):
    """The audit's robot: its code, its one trial in its world, and its logs."""
    _, drawn = next(filtered_draws(session, AUDIT_SEED, start=AUDIT_DRAW))
    job = Job(AUDIT_ROBOT, str(drawn.code), drawn.posture, AUDIT_SEED)
    trace = robot_trace(session, job)
    assert trace is not None
    return job, trace, make_logs(trace, Loggers(), rng_for(AUDIT_SEED, Purpose.SENSORS, AUDIT_ROBOT, 0))


@pytest.mark.parametrize("name", sorted(FOOLED_AT))
def test_one_joint_read_wrong_is_never_certified_wrong_at_any_size(session, robot, name, tmp_path):
    job, trace, logs = robot
    d = next(i for i, departure in enumerate(DEPARTURES) if departure.name == name)
    departure = DEPARTURES[d]
    for s, size in enumerate(departure.sizes):
        rng = rng_for(AUDIT_SEED, Purpose.SENSORS, AUDIT_ROBOT, departure_stream(d, s))
        changed, streams, settings = departure.make(trace, logs, size, rng)
        answer, _ = identify_bag(session, write_ros2(changed, tmp_path / f"{s}"), streams, settings)
        exact = str(answer.code) == job.code
        assert exact or not answer.certified, (size, str(answer.code), answer.margin_nats, answer.freed)
        if size == FOOLED_AT[name]:  # the declared margin alone certified a wrong code here
            assert not exact and answer.consistency.consistent and answer.margin_nats >= GEOMETRY_MARGIN_NATS
            assert answer.stopped is Stopped.NOT_UNIQUE
            freed = freed_margin(answer.search, TermPriors.of(settings, HeightNoise.of(settings)))
            assert str(freed.rival) == job.code and freed.nats < FREED_MARGIN_NATS, freed


TILT_SEED = 1042982466  # bench/identify.py --audit --departures "mounted tilted", a smoke run
TILT_ROBOT, TILT_DRAW = 2, 10  # its robot 2 (7_5_3_4_...), the 10th draw of its sampling stream
TILT_FOOLED_DEG = 2.0


def test_an_imu_tilt_a_wrong_code_leant_with_is_caught_with_the_tilt_freed_for_each(session, tmp_path):
    """The failing case first: an IMU mounted 2 deg off level and declared level. A wrong
    code whose legs lean with it was consistent and 71 nats ahead, past the 60 the IMU
    path certifies at; only the residual charge (1.19x) kept it under, by a hair. A level
    test on the answer cannot see it: the wrong code absorbed the tilt. With a tilt freed
    for each code alike the true code leads it by hundreds of nats, so the freed ranking
    refuses it whatever the margin; and at every size of the sweep the answer is right or
    refused."""
    _, drawn = next(filtered_draws(session, TILT_SEED, start=TILT_DRAW))
    job = Job(TILT_ROBOT, str(drawn.code), drawn.posture, TILT_SEED)
    trace = robot_trace(session, job)
    logs = make_logs(trace, Loggers(), rng_for(TILT_SEED, Purpose.SENSORS, TILT_ROBOT, 0))
    d = next(i for i, departure in enumerate(DEPARTURES) if departure.name == "imu mounted tilted, undeclared")
    for s, size in enumerate(DEPARTURES[d].sizes):
        rng = rng_for(TILT_SEED, Purpose.SENSORS, TILT_ROBOT, departure_stream(d, s))
        changed, streams, settings = DEPARTURES[d].make(trace, logs, size, rng)
        answer, _ = identify_bag(session, write_ros2(changed, tmp_path / f"{s}"), streams, settings)
        assert str(answer.code) == job.code or not answer.certified, (size, str(answer.code), answer.margin_nats)
        if size == TILT_FOOLED_DEG:
            assert (
                str(answer.code) != job.code
                and answer.consistency.consistent
                and answer.margin_nats > PROPRIOCEPTIVE_MARGIN_NATS
            )
            freed = imu_freed_margin(answer.search, settings, HeightNoise.of(settings))
            assert str(freed.rival) == job.code and freed.nats < -100.0, freed
