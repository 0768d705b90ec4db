"""Configuration code -> URDF, built from yourdfpy objects.

Naming convention (other tools rely on it): the base link is `base`; leg k (1..4, code
order) has links `leg{k}_mount`, `leg{k}_module1`, `leg{k}_module2`, `leg{k}_link` and the
frame link `leg{k}_foot`; its revolute joints are `leg{k}_joint{1,2,3}`.
Files are content-addressed because PyBullet caches a URDF by its path.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import yourdfpy as ud
from lxml import etree
from morphid.schemas.constants import (
    BODY_INERTIA,
    BODY_MASS_KG,
    LEG_COM_M,
    LEG_INERTIA,
    LEG_MASS_KG,
    MODULE_COM_M,
    MODULE_INERTIA,
    MODULE_MASS_KG,
    MOTOR_FORCE_NM,
    MOTOR_MAX_VELOCITY_RAD_S,
    MOUNT_COM_M,
    MOUNT_INERTIA,
    MOUNT_MASS_KG,
    NUM_LEGS,
    TARGET_SCALE_RAD,
)
from morphid.schemas.files import write_atomic
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.schemas.world import LEG_MASS_LINKS
from morphid.workers.body_mesh import BODY_MESH_NAME, body_mesh_obj
from morphid.workers.kinematics import foot_origin, leg_origins, translation
from morphid.workers.leg_shapes import LEG_SHAPES, Box, Shape

BASE_LINK = "base"
FRAME_MASS_KG = 1e-6  # the foot frame link; PyBullet gives a link without inertia 1 kg
LEG_COLOURS = ((0.85, 0.25, 0.2, 1), (0.2, 0.65, 0.3, 1), (0.2, 0.4, 0.85, 1), (0.9, 0.7, 0.15, 1))
_GREY = ud.Material("grey", ud.Color(np.array([0.6, 0.6, 0.62, 1.0])))
_DARK = ud.Material("dark", ud.Color(np.array([0.2, 0.2, 0.22, 1.0])))
_LEG_MATERIALS = tuple(ud.Material(f"leg{k + 1}", ud.Color(np.array(c))) for k, c in enumerate(LEG_COLOURS))


def foot_links() -> list[str]:
    return [f"leg{k}_foot" for k in range(1, NUM_LEGS + 1)]


def mass_links() -> list[str]:
    """The links with mass, in schemas.world's mass_scales order: the body, then each leg's chain."""
    return [BASE_LINK] + [f"leg{k}_{link}" for k in range(1, NUM_LEGS + 1) for link in LEG_MASS_LINKS]


def contact_links() -> list[str]:
    """Links that carry the rounded feet, i.e. the links that should touch the ground."""
    return [f"leg{k}_link" for k in range(1, NUM_LEGS + 1)]


def _inertial(mass: float, com: tuple[float, float, float], inertia: tuple[float, ...]) -> ud.Inertial:
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return ud.Inertial(origin=translation(*com), mass=mass, inertia=tensor)


def _geometry(shape: Shape) -> tuple[np.ndarray, ud.Geometry]:
    """(origin, geometry) of one shape of leg_shapes in its link frame."""
    if isinstance(shape, Box):
        return translation(*shape.centre), ud.Geometry(box=ud.Box(size=2 * np.asarray(shape.half_extent)))
    return translation(*shape.centre), ud.Geometry(sphere=ud.Sphere(radius=shape.radius))


def _shapes(name: str, parts: list[tuple[np.ndarray, ud.Geometry]], material: ud.Material) -> dict:
    return {
        "visuals": [
            ud.Visual(name=f"{name}_v{i}", origin=o, geometry=g, material=material) for i, (o, g) in enumerate(parts)
        ],
        "collisions": [ud.Collision(name=f"{name}_c{i}", origin=o, geometry=g) for i, (o, g) in enumerate(parts)],
    }


def _parts(link: str) -> list[tuple[np.ndarray, ud.Geometry]]:
    return [_geometry(shape) for shape in LEG_SHAPES[link]]


def _revolute(name: str, parent: str, child: str, origin: np.ndarray) -> ud.Joint:
    limit = ud.Limit(
        effort=MOTOR_FORCE_NM, velocity=MOTOR_MAX_VELOCITY_RAD_S, lower=-TARGET_SCALE_RAD, upper=TARGET_SCALE_RAD
    )
    return ud.Joint(name, "revolute", parent, child, origin=origin, axis=np.array([0.0, 0.0, 1.0]), limit=limit)


def _leg(k: int, leg: LegCode) -> tuple[list[ud.Link], list[ud.Joint]]:
    mount, j1, j2, j3 = leg_origins(leg)
    p = f"leg{k}"
    colour = _LEG_MATERIALS[k - 1]
    links = [
        ud.Link(
            f"{p}_mount",
            inertial=_inertial(MOUNT_MASS_KG, MOUNT_COM_M, MOUNT_INERTIA),
            **_shapes(f"{p}_mount", _parts("mount"), _DARK),
        ),
        ud.Link(
            f"{p}_module1",
            inertial=_inertial(MODULE_MASS_KG, MODULE_COM_M, MODULE_INERTIA),
            **_shapes(f"{p}_module1", _parts("module1"), colour),
        ),
        ud.Link(
            f"{p}_module2",
            inertial=_inertial(MODULE_MASS_KG, MODULE_COM_M, MODULE_INERTIA),
            **_shapes(f"{p}_module2", _parts("module2"), colour),
        ),
        ud.Link(
            f"{p}_link",
            inertial=_inertial(LEG_MASS_KG, LEG_COM_M, LEG_INERTIA),
            **_shapes(f"{p}_link", _parts("link"), _GREY),
        ),
        ud.Link(f"{p}_foot", inertial=_inertial(FRAME_MASS_KG, (0.0, 0.0, 0.0), (1e-12, 1e-12, 1e-12, 0.0, 0.0, 0.0))),
    ]
    joints = [
        ud.Joint(f"{p}_mount_joint", "fixed", BASE_LINK, f"{p}_mount", origin=mount),
        _revolute(f"{p}_joint1", f"{p}_mount", f"{p}_module1", j1),
        _revolute(f"{p}_joint2", f"{p}_module1", f"{p}_module2", j2),
        _revolute(f"{p}_joint3", f"{p}_module2", f"{p}_link", j3),
        ud.Joint(f"{p}_foot_joint", "fixed", f"{p}_link", f"{p}_foot", origin=foot_origin()),
    ]
    return links, joints


def build_robot(code: RobotCode) -> ud.Robot:
    body_geometry = ud.Geometry(mesh=ud.Mesh(filename=BODY_MESH_NAME))
    base = ud.Link(
        BASE_LINK,
        inertial=_inertial(BODY_MASS_KG, (0.0, 0.0, 0.0), BODY_INERTIA),
        **_shapes("base", [(np.eye(4), body_geometry)], _GREY),
    )
    links, joints = [base], []
    for k, leg in enumerate(code.legs, start=1):
        leg_links, leg_joints = _leg(k, leg)
        links += leg_links
        joints += leg_joints
    materials = [_GREY, _DARK, *_LEG_MATERIALS]
    return ud.Robot(name=f"morphid_{code}", links=links, joints=joints, materials=materials)


def urdf_xml(code: RobotCode) -> str:
    urdf = ud.URDF(
        robot=build_robot(code),
        build_scene_graph=False,
        load_meshes=False,
        filename_handler=ud.filename_handler_null,
    )
    return etree.tostring(urdf.write_xml(), xml_declaration=True, encoding="UTF-8", pretty_print=True).decode()


def urdf_sha256(xml: str) -> str:
    return hashlib.sha256(xml.encode()).hexdigest()


def write_urdf(code: RobotCode, out_dir: str | Path, xml: str | None = None) -> Path:
    """Write the robot's URDF (and the shared body mesh) into out_dir; returns the URDF path.

    The file name carries a hash of the content, so a changed robot never reuses a path
    that PyBullet may have cached; an existing file with the right name is left as is.
    A caller that already built the XML passes it, so it is not built twice.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mesh = out / BODY_MESH_NAME
    if not mesh.exists() or mesh.read_text() != body_mesh_obj():
        write_atomic(mesh, body_mesh_obj().encode())
    xml = xml if xml is not None else urdf_xml(code)
    path = out / f"{code}.{urdf_sha256(xml)[:12]}.urdf"
    if not path.exists():
        write_atomic(path, xml.encode())
    return path
