"""The generated URDF against the spec-2.1 chain, written out here independently."""

import math

import numpy as np
import pytest
import yourdfpy
from morphid.schemas.model_inputs import JOINT_NAMES
from morphid.schemas.morphology import RobotCode, sample_code
from morphid.workers.urdf import write_urdf


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


def _tr(x, y, z):
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def spec_foot(face, c1, c2, c3, q):
    """Spec 2.1, transcribed literally."""
    layer = face // 5
    alpha = math.radians((37.38, 79.19, 100.81, 142.62)[layer])
    gamma = math.radians((0, 0, 36, 36)[layer] + 72 * (face % 5))
    mount = _rz(gamma) @ _rx(alpha) @ _rz(((c1 + 3) % 12) * math.pi / 6) @ _tr(0, 0, 0.08940753778625156)
    r1 = np.eye(4)
    r1[:3, :3] = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]
    chain = mount @ _tr(0, 0, 0.04) @ r1 @ _rz(q[0])
    chain = chain @ _tr(0.0816, 0, 0) @ _rx(c2 * math.pi / 6) @ _rz(q[1])
    chain = chain @ _tr(0.0816, 0, 0) @ _rx(c3 * math.pi / 6) @ _rz(q[2])
    return (chain @ _tr(0.0612, -0.13431, 0))[:3, 3]


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    rng = np.random.default_rng(11)
    out = tmp_path_factory.mktemp("urdf")
    return [(code, yourdfpy.URDF.load(str(write_urdf(code, out)))) for code in (sample_code(rng) for _ in range(12))]


def test_joint_naming_convention(robots):
    for _, urdf in robots:
        assert urdf.actuated_joint_names == list(JOINT_NAMES)
        assert urdf.base_link == "base"
        assert all(f"leg{k}_foot" in urdf.link_map for k in range(1, 5))


def test_forward_kinematics_matches_the_spec_formulas(robots):
    rng = np.random.default_rng(5)
    for code, urdf in robots:
        for _ in range(4):
            q = rng.uniform(-math.pi / 3, math.pi / 3, size=12)
            urdf.update_cfg(q)
            for k, leg in enumerate(code.legs):
                got = urdf.get_transform(f"leg{k + 1}_foot", "base")[:3, 3]
                want = spec_foot(leg.face, leg.c1, leg.c2, leg.c3, q[3 * k : 3 * k + 3])
                np.testing.assert_allclose(got, want, atol=1e-5)


def test_mirrored_legs_at_equal_angles_have_x_mirrored_feet(robots):
    rng = np.random.default_rng(6)
    for _, urdf in robots:
        right = rng.uniform(-math.pi / 3, math.pi / 3, size=6)
        urdf.update_cfg(np.concatenate([right, right[3:], right[:3]]))
        for a, b in ((1, 4), (2, 3)):
            fa = urdf.get_transform(f"leg{a}_foot", "base")[:3, 3]
            fb = urdf.get_transform(f"leg{b}_foot", "base")[:3, 3]
            np.testing.assert_allclose(fb, fa * [-1, 1, 1], atol=1e-9)


def test_files_are_content_addressed(tmp_path):
    a, b = (
        RobotCode.parse("10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"),
        RobotCode.parse("10_9_3_10_6_0_1_0_9_0_11_0_14_3_9_2"),
    )
    pa, pb = write_urdf(a, tmp_path), write_urdf(b, tmp_path)
    assert pa != pb
    assert write_urdf(a, tmp_path) == pa
    assert (tmp_path / "morphid-body.obj").exists()
