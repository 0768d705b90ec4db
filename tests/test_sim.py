import hashlib

import numpy as np
import pytest
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import TOTAL_MASS_KG, UPRIGHT_LIMIT_RAD
from morphid.schemas.gait import trial_targets
from morphid.schemas.morphology import RobotCode
from morphid.schemas.seeding import Purpose, rng_for
from morphid.workers.babbling import babble_trial
from morphid.workers.body_mesh import BODY_MESH_NAME
from morphid.workers.bullet import pybullet
from morphid.workers.posture import REJECTION_REASONS, find_rest_posture
from morphid.workers.sampling import take_accepted
from morphid.workers.sim import PhysicsSession
from morphid.workers.urdf import urdf_xml

PAPER_EXAMPLE = RobotCode.parse("10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    with PhysicsSession(tmp_path_factory.mktemp("urdf")) as s:
        yield s


def test_loads_with_twelve_revolute_joints_and_the_spec_masses(session):
    robot = session.load(PAPER_EXAMPLE)
    p = robot.client
    kinds = [p.getJointInfo(robot.body, j)[2] for j in range(p.getNumJoints(robot.body))]
    assert kinds.count(pybullet.JOINT_REVOLUTE) == 12
    masses = {robot.link_names[j]: p.getDynamicsInfo(robot.body, j)[0] for j in range(-1, p.getNumJoints(robot.body))}
    assert masses["base"] == pytest.approx(0.4228)
    assert masses["leg3_module2"] == pytest.approx(0.10689)
    assert masses["leg2_link"] == pytest.approx(0.12059)
    assert sum(masses.values()) == pytest.approx(TOTAL_MASS_KG, abs=1e-3)
    inertia = p.getDynamicsInfo(robot.body, -1)[2]
    assert inertia == pytest.approx((2.375e-3,) * 3)  # from the file, not recomputed from shapes


def test_accepted_rest_posture_stands_for_1000_more_steps(session):
    accepted, _ = take_accepted(session, 3, seed=2)
    for _, result in accepted:
        posture = result.posture
        robot = session.load(result.code)
        robot.reset(np.asarray(posture.angles), posture.base_position, posture.base_orientation)
        robot.step(1000)
        pose = robot.base_pose()
        assert np.all(np.abs(pose.euler[:2]) < UPRIGHT_LIMIT_RAD)
        assert np.linalg.norm(pose.position - posture.base_position) < 0.02
        assert "base" not in robot.ground_contacts()
        assert pose.position[2] > robot.foot_positions()[:, 2].max()


def test_a_trial_commands_exactly_the_targets_a_reader_recomputes(session):
    """Shards store no targets (format 2); what the motors were told must be what
    trial_targets gives from the stored rest posture and gait parameters, bit for bit."""
    [(_, result)], _ = take_accepted(session, 1, seed=2)
    robot = session.load(result.code)
    commanded, command = [], robot.command
    robot.command = lambda targets: (commanded.append(np.array(targets)), command(targets))
    arrays = babble_trial(robot, result.posture, BabblingSettings(trials=1, steps=2), rng_for(0, Purpose.BABBLING, 0))
    assert arrays is not None
    parameters, rest = arrays[0], arrays[1]
    assert parameters.dtype == rest.dtype == np.float32
    recomputed = trial_targets(rest, parameters)
    assert np.array_equal(np.array(commanded), recomputed.astype(np.float64))


def test_a_trial_whose_recording_is_not_finite_is_rerun_like_a_fall(session):
    """PyBullet reporting NaN (a blown-up simulation; forced here on one sub-step's joint
    readings) must not reach a shard, whose writer refuses it: the trial is aborted."""
    [(_, result)], _ = take_accepted(session, 1, seed=2)
    robot = session.load(result.code)
    settings, rng = BabblingSettings(trials=1, steps=2), rng_for(0, Purpose.BABBLING, 0)
    readings, read = [], robot.joint_positions
    robot.joint_positions = lambda: (readings.append(1), np.full(12, np.nan) if len(readings) == 5 else read())[1]
    assert babble_trial(robot, result.posture, settings, rng) is None
    robot.joint_positions = read
    assert babble_trial(robot, result.posture, settings, rng_for(0, Purpose.BABBLING, 0)) is not None


def test_filter_is_deterministic_and_reports_reasons(session):
    first = find_rest_posture(session, PAPER_EXAMPLE, rng_for(1, Purpose.SAMPLING, 0, 0))
    again = find_rest_posture(session, PAPER_EXAMPLE, rng_for(1, Purpose.SAMPLING, 0, 0))
    assert first.accepted and again.accepted
    assert first.posture.angles == again.posture.angles
    _, rejected = take_accepted(session, 6, seed=4)
    assert rejected, "six accepted robots should come with at least one that cannot stand"
    assert set(rejected) <= set(REJECTION_REASONS)


def test_client_is_replaced_after_a_bounded_number_of_robots(tmp_path):
    with PhysicsSession(tmp_path, robots_per_client=2) as session:
        clients = [session.load(PAPER_EXAMPLE).client for _ in range(3)]
    assert clients[0] is clients[1] and clients[2] is not clients[0]


def test_a_private_session_keeps_no_urdf_and_removes_its_folder():
    session = PhysicsSession(robots_per_client=1)
    folder = session.urdf_dir
    robots = [session.load(PAPER_EXAMPLE) for _ in range(2)]  # the second load replaces the client
    assert [p.name for p in folder.iterdir()] == [BODY_MESH_NAME]
    assert robots[1].urdf_sha256 == hashlib.sha256(urdf_xml(PAPER_EXAMPLE).encode()).hexdigest()
    session.close()
    assert not folder.exists()
